# Exercised by tests/test_world_scene.py, tests/test_kinematics.py
"""The Franka FR3 arm facts the simulation and the analytic kinematics share (one place each).

Lengths in metres, angles in radians. Imports nothing heavier than numpy, so `robot.kinematics`
(above this layer) reads them without loading MuJoCo.
"""

from __future__ import annotations

import math
from typing import Final, overload

import numpy as np

HOME_JOINT_POSITIONS: Final[np.ndarray] = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])
"""Franka's "ready" pose (rad): hand pointing straight down with the fingers closing along base y,
TCP about 0.31 m in front of the base and 0.49 m above the table."""

TCP_OFFSET_M: Final[float] = 0.1034
"""Distance from the flange (the hand's mounting frame) to the tool centre point midway between
the fingertips, along the hand's and the flange's z axis."""

GRIPPER_OPEN: Final[float] = 0.0
GRIPPER_CLOSED: Final[float] = 1.0
GRIPPER_CLOSED_THRESHOLD: Final[float] = 0.5
"""A gripper command (0 open .. 1 closed) at or above this asks for a closed hand."""


@overload
def gripper_closed(command: float) -> bool: ...
@overload
def gripper_closed(command: np.ndarray) -> np.ndarray: ...
def gripper_closed(command: float | np.ndarray) -> bool | np.ndarray:
    """Whether gripper command(s) ask for a closed hand: command >= `GRIPPER_CLOSED_THRESHOLD`.

    A scalar gives a bool, an array an elementwise boolean array. The one comparison every layer
    uses, so a command of exactly 0.5 means the same thing to the simulation, the Franka backend,
    the controllers, training and the importers.
    """
    if isinstance(command, np.ndarray):
        return command >= GRIPPER_CLOSED_THRESHOLD
    return bool(command >= GRIPPER_CLOSED_THRESHOLD)
