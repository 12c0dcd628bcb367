# Exercised by tests/test_dataset.py, tests/test_lerobot.py
"""The in-memory episode: the unit that datasets store, models train on and evaluations record.

One episode is one demonstration of one intent (a task or a correction). Arrays have one row per
control step, T rows in all; row t is the state observed at step t and the action taken from it.
Frames and units as in `lilac_robot.robot.base` (base frame, metres, radians, (w, x, y, z)).

Actions (both spaces are stored; a model trains on one):
    ee-delta    (T, 6): [p_{t+1} - p_t, rotvec(R_{t+1} R_t^T)] -- tool position change (m) and
                rotation change as a rotation vector (rad), base frame, over one control period.
    joint-delta (T, 7): q_{t+1} - q_t (rad).
The last row's action is the one commanded at the final step (zero for a finished demonstration).

What the actions are (`metadata["labels"]`, `LABEL_KINDS`):
    executed      (the default) what the arm did: differences of consecutive recorded states.
    expert        the scripted expert's command for each recorded state (its twist times the
                  control period; the joint-delta row is the IK's joint step for that twist): data
                  aggregation relabels every state a simulated user visited with what the expert
                  would have done there (`aggregation`).
    intervention  only the rows flagged in `intervention` are supervision (a person took over the
                  arm there, HG-DAgger); the others show what the model under test did, and
                  training leaves them out.
`intervention` (T,) bool marks the steps during which a person or the expert had taken over from
the controller under test; None (the default) means no step was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lilac_robot.choices import ACTION_SPACES
from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, alpha_label

ActionSpace = Literal["ee-delta", "joint-delta"]
ACTION_DIMS: dict[str, int] = dict(zip(ACTION_SPACES, (6, 7)))
Source = Literal["expert", "teleop", "lila-import", "lerobot-import"]
SOURCES: tuple[str, ...] = ("expert", "teleop", "lila-import", "lerobot-import")
LABEL_KINDS: tuple[str, ...] = ("executed", "expert", "intervention")

# Plausibility bounds (`Episode.validate`): far beyond any robot's, so they refuse only corrupt data.
CONTROL_RATE_RANGE_HZ: tuple[float, float] = (1e-3, 1000.0)
MAX_EPISODE_STEPS = 1_000_000
MAX_ABS_POSITION_M = 100.0  # TCP and object positions, base frame
MAX_ABS_JOINT_RAD = 100.0
MAX_ACTION_SPEED = 100.0  # |action| x control rate: m/s or rad/s (a Franka moves its TCP < 2 m/s, joints < 2.7 rad/s)
MAX_GRIPPER_WIDTH_M = 0.5
_BOUNDS: dict[str, tuple[float, float, str]] = {
    "joint_positions": (-MAX_ABS_JOINT_RAD, MAX_ABS_JOINT_RAD, "rad"),
    "ee_position": (-MAX_ABS_POSITION_M, MAX_ABS_POSITION_M, "m"),
    "gripper_width": (0.0, MAX_GRIPPER_WIDTH_M, "m"),
    "gripper_command": (0.0, 1.0, "(0 open, 1 closed)"),
    "object_positions": (-MAX_ABS_POSITION_M, MAX_ABS_POSITION_M, "m"),
}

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
    intervention: np.ndarray | None = None  # (T,) bool, see the module docstring

    @property
    def num_steps(self) -> int:
        """T, the number of control steps."""
        return int(self.joint_positions.shape[0])

    def actions(self, space: ActionSpace) -> np.ndarray:
        """The (T, d) action array of the named action space."""
        return self.actions_ee_delta if space == "ee-delta" else self.actions_joint_delta

    @property
    def labels(self) -> str:
        """What the actions are: one of `LABEL_KINDS` (module docstring)."""
        return str(self.metadata.get("labels", "executed"))

    @property
    def intervened(self) -> np.ndarray:
        """(T,) bool: the steps during which someone had taken over (all False without `intervention`)."""
        if self.intervention is None:
            return np.zeros(self.num_steps, dtype=bool)
        return np.asarray(self.intervention, dtype=bool)

    def validate(self, where: str = "episode") -> None:
        """Raise `UserInputError` (one sentence naming `where`) unless the episode is well formed.

        Checks: known intent and source, a finite control rate in `CONTROL_RATE_RANGE_HZ`, 1 to
        `MAX_EPISODE_STEPS` steps, every per-step array real-valued with T rows of the documented row
        shape, finite and within its plausibility bound (`_BOUNDS`; actions: |a| x rate <=
        `MAX_ACTION_SPEED`), unit quaternions (|q| within 1e-3 of 1), metadata a dict, and every
        utterance a string whose intent is known with its fixed alpha label.
        """
        if self.intent not in INTENT_IDS:
            raise UserInputError(f"{where} has unknown intent id {self.intent!r}; valid ids are: {', '.join(INTENT_IDS)}")
        if self.source not in SOURCES:
            raise UserInputError(f"{where} has unknown source {self.source!r}; valid sources are: {', '.join(SOURCES)}")
        low_rate, high_rate = CONTROL_RATE_RANGE_HZ
        if not low_rate <= self.control_rate_hz <= high_rate:
            raise UserInputError(
                f"{where} has control rate {self.control_rate_hz} Hz; it must be between {low_rate:g} and {high_rate:g} Hz"
            )
        if not isinstance(self.metadata, dict):
            raise UserInputError(f"{where} has metadata of type {type(self.metadata).__name__}; it must be a JSON object")
        num_steps = self.num_steps
        if not 1 <= num_steps <= MAX_EPISODE_STEPS:
            raise UserInputError(f"{where} has {num_steps} steps; an episode needs 1 to {MAX_EPISODE_STEPS} steps")
        speed_bound = MAX_ACTION_SPEED / self.control_rate_hz
        for name, row_shape in PER_STEP_ROW_SHAPES.items():
            expected = (num_steps,) + tuple(len(self.object_names) if d == "N" else d for d in row_shape)
            array = np.asarray(getattr(self, name))
            if array.shape != expected:
                raise UserInputError(
                    f"{where} has {name} of shape {array.shape} but needs {expected} "
                    f"(T = {num_steps} steps from joint_positions, {len(self.object_names)} objects); every per-step array needs T rows"
                )
            if array.dtype.kind not in "fiub":
                raise UserInputError(f"{where} has {name} of type {array.dtype}; every value must be a real number")
            if not np.all(np.isfinite(array)):
                raise UserInputError(f"{where} has non-finite values in {name}; every number must be finite")
            if name.startswith("actions_"):
                low, high, unit = (
                    -speed_bound,
                    speed_bound,
                    f"per step (|a| x {self.control_rate_hz:g} Hz <= {MAX_ACTION_SPEED:g} m/s or rad/s)",
                )
            elif name in _BOUNDS:
                low, high, unit = _BOUNDS[name]
            else:
                continue  # ee_quat: the unit-norm check below
            if array.size and (array.min() < low or array.max() > high):
                worst = array.min() if array.min() < low else array.max()
                raise UserInputError(
                    f"{where} has {name} value {worst:g}, outside the plausible range {low:g} to {high:g} {unit}; the data is corrupt"
                )
        if self.labels not in LABEL_KINDS:
            raise UserInputError(f"{where} has metadata labels {self.labels!r}; it must be one of: {', '.join(LABEL_KINDS)}")
        if self.intervention is not None:
            flags = np.asarray(self.intervention)
            if flags.shape != (num_steps,) or flags.dtype.kind not in "biu" or not np.isin(flags, (0, 1)).all():
                raise UserInputError(
                    f"{where} has intervention flags of shape {flags.shape} and type {flags.dtype}; they must be T = {num_steps} values of 0 or 1"
                )
        if self.labels == "intervention" and not self.intervened.any():
            raise UserInputError(f"{where} is labelled by its interventions but flags none; it holds no supervision")
        if np.max(np.abs(np.linalg.norm(self.ee_quat, axis=1) - 1.0)) > 1e-3:
            raise UserInputError(f"{where} has ee_quat rows that are not unit quaternions; store (w, x, y, z) with norm 1")
        for utterance in self.utterances:
            if not isinstance(utterance.text, str):
                raise UserInputError(f"{where} has an utterance of type {type(utterance.text).__name__}; utterances are strings")
            if utterance.intent not in INTENT_IDS:
                raise UserInputError(f"{where} has an utterance with unknown intent id {utterance.intent!r}")
            if utterance.alpha != alpha_label(utterance.intent):
                raise UserInputError(
                    f"{where} labels {utterance.text!r} with alpha {utterance.alpha}, but intent "
                    f"{utterance.intent!r} has alpha {alpha_label(utterance.intent)}"
                )
