# Exercised by tests/test_control_endeff.py, tests/test_control_imitation.py
"""The gripper toggle every controller shares: one button opens a closed gripper and closes an open one."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from lilac_robot.robot.base import GRIPPER_CLOSED, GRIPPER_OPEN
from lilac_robot.world.arm import gripper_closed


class GripperToggle:
    """Holds the commanded gripper state (0 open, 1 closed) and flips it on each button press."""

    def __init__(self, initial: float = GRIPPER_OPEN) -> None:
        self.command = float(initial)

    def reset(self, initial: float = GRIPPER_OPEN) -> None:
        """Start over with the gripper commanded to `initial`."""
        self.command = float(initial)

    def update(self, pressed: bool) -> float:
        """Flip the command if `pressed`; return the command in force."""
        if pressed:
            self.command = GRIPPER_OPEN if gripper_closed(self.command) else GRIPPER_CLOSED
        return self.command


@runtime_checkable
class HasGripperToggle(Protocol):
    """A controller whose gripper the person operates with the shared toggle (`gripper`)."""

    gripper: GripperToggle
