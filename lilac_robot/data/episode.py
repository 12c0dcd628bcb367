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

ActionSpace = Literal["ee-delta", "joint-delta"]
ACTION_DIMS: dict[str, int] = {"ee-delta": 6, "joint-delta": 7}
Source = Literal["expert", "teleop", "lila-import"]


@dataclass(frozen=True)
class Utterance:
    """A sentence that describes the episode, with the intent it names and that intent's alpha."""

    text: str
    intent: str
    alpha: float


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
