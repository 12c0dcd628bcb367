# Exercised by tests/test_users_simulated.py
"""What each method lets a person do (`METHOD_TRAITS`), and where a simulated user's wanted motion
comes from (`Planner`): the interface the simulated user adapts to, the same decision rules for all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

from lilac_robot.robot.base import Command, Observation

CorrectionEnd = Literal["button", "repeat-instruction"]


class Planner(Protocol):
    """Where "the motion I want" comes from: the scripted expert's interface."""

    def reset(self, observation: Observation) -> None: ...

    def act(self, observation: Observation) -> Command: ...


@dataclass(frozen=True)
class MethodTraits:
    """What a method lets a person do (the interface, not a per-method tuning of the rules).

    Attributes:
        speaks_instruction: the method takes a language instruction.
        correction_end: how a correction is ended, or None if the method takes no corrections.
        joystick: the person steers with z through a control space.
        modes: the method has end-effector modes to cycle.
        gripper_button: the person operates the gripper.
    """

    speaks_instruction: bool
    correction_end: CorrectionEnd | None
    joystick: bool
    modes: bool = False
    gripper_button: bool = True


# LILA takes no corrections: as in the paper's user study, it holds one instruction per episode.
METHOD_TRAITS: dict[str, MethodTraits] = {
    "lilac": MethodTraits(speaks_instruction=True, correction_end="button", joystick=True),
    "lila": MethodTraits(speaks_instruction=True, correction_end=None, joystick=True),
    "nolang": MethodTraits(speaks_instruction=False, correction_end=None, joystick=True),
    "endeff": MethodTraits(speaks_instruction=False, correction_end=None, joystick=True, modes=True),
    "imitation": MethodTraits(speaks_instruction=True, correction_end="repeat-instruction", joystick=False, gripper_button=False),
}
