"""The in-memory episode: the unit that datasets store, models train on and evaluations record.

One episode is one demonstration of one intent (a task or a correction). Arrays have one row per
control step, T rows in all; row t is the state observed at step t and the action taken from it.
Frames and units as in `lilac_robot.robot.base` (base frame, metres, radians, (w, x, y, z)).

Actions (both spaces are stored; a model trains on one):
    ee-delta    (T, 6): [p_{t+1} - p_t, rotvec(R_{t+1} R_t^T)] -- tool position change (m) and
                rotation change as a rotation vector (rad), base frame, over one control period.
    joint-delta (T, 7): q_{t+1} - q_t (rad).
The last row's action is the one commanded at the final step (zero for a finished demonstration).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, alpha_label

ActionSpace = Literal["ee-delta", "joint-delta"]
ACTION_DIMS: dict[str, int] = {"ee-delta": 6, "joint-delta": 7}
Source = Literal["expert", "teleop", "lila-import"]
SOURCES: tuple[str, ...] = ("expert", "teleop", "lila-import")

# Per-step arrays and the shape of one row (N = number of tracked objects).
PER_STEP_ROW_SHAPES: dict[str, tuple[int | str, ...]] = {
    "joint_positions": (7,),
    "ee_position": (3,),
    "ee_quat": (4,),
    "gripper_width": (),
    "gripper_command": (),
    "object_positions": ("N", 3),
    "actions_ee_delta": (6,),
    "actions_joint_delta": (7,),
}


@dataclass(frozen=True)
class Utterance:
    """A sentence that describes the episode, with the intent it names and that intent's alpha."""

    text: str
    intent: str
    alpha: float


def make_utterance(text: str, intent: str) -> Utterance:
    """An `Utterance` of `text` naming `intent`, labelled with that intent's fixed alpha."""
    return Utterance(text=text, intent=intent, alpha=alpha_label(intent))


@dataclass
class Episode:
    """One demonstration; see the module docstring for the meaning of each array."""

    intent: str
    source: Source
    control_rate_hz: float
    object_names: tuple[str, ...]
    utterances: list[Utterance]
    joint_positions: np.ndarray  # (T, 7) rad
    ee_position: np.ndarray  # (T, 3) m
    ee_quat: np.ndarray  # (T, 4) (w, x, y, z)
    gripper_width: np.ndarray  # (T,) m
    gripper_command: np.ndarray  # (T,) 0 open / 1 closed
    object_positions: np.ndarray  # (T, N, 3) m, N = len(object_names)
    actions_ee_delta: np.ndarray  # (T, 6)
    actions_joint_delta: np.ndarray  # (T, 7)
    seed: int | None = None
    metadata: dict[str, object] = field(default_factory=dict)

    @property
    def num_steps(self) -> int:
        """T, the number of control steps."""
        return int(self.joint_positions.shape[0])

    def actions(self, space: ActionSpace) -> np.ndarray:
        """The (T, d) action array of the named action space."""
        return self.actions_ee_delta if space == "ee-delta" else self.actions_joint_delta

    def validate(self, where: str = "episode") -> None:
        """Raise `UserInputError` (one sentence naming `where`) unless the episode is well formed.

        Checks: known intent and source, a positive control rate, every per-step array with T rows
        of the documented row shape, finite numbers, unit quaternions (|q| within 1e-3 of 1), and
        every utterance's intent known with its fixed alpha label.
        """
        if self.intent not in INTENT_IDS:
            raise UserInputError(f"{where} has unknown intent id {self.intent!r}; valid ids are: {', '.join(INTENT_IDS)}")
        if self.source not in SOURCES:
            raise UserInputError(f"{where} has unknown source {self.source!r}; valid sources are: {', '.join(SOURCES)}")
        if not self.control_rate_hz > 0:
            raise UserInputError(f"{where} has control rate {self.control_rate_hz} Hz; it must be positive")
        num_steps = self.num_steps
        for name, row_shape in PER_STEP_ROW_SHAPES.items():
            expected = (num_steps,) + tuple(len(self.object_names) if d == "N" else d for d in row_shape)
            array = np.asarray(getattr(self, name))
            if array.shape != expected:
                raise UserInputError(
                    f"{where} has {name} of shape {array.shape} but needs {expected} "
                    f"(T = {num_steps} steps from joint_positions, {len(self.object_names)} objects); every per-step array needs T rows"
                )
            if not np.all(np.isfinite(array)):
                raise UserInputError(f"{where} has non-finite values in {name}; every number must be finite")
        if num_steps and np.max(np.abs(np.linalg.norm(self.ee_quat, axis=1) - 1.0)) > 1e-3:
            raise UserInputError(f"{where} has ee_quat rows that are not unit quaternions; store (w, x, y, z) with norm 1")
        for utterance in self.utterances:
            if utterance.intent not in INTENT_IDS:
                raise UserInputError(f"{where} has an utterance with unknown intent id {utterance.intent!r}")
            if utterance.alpha != alpha_label(utterance.intent):
                raise UserInputError(
                    f"{where} labels {utterance.text!r} with alpha {utterance.alpha}, but intent "
                    f"{utterance.intent!r} has alpha {alpha_label(utterance.intent)}"
                )
