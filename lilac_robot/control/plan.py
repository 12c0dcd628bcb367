# Exercised by tests/test_takeover.py
"""A controller that drives the arm on its own: each step it sends a plan's command for the observation.

The takeover controller of simulated data aggregation (`aggregation`): where a person would take
the arm over and drive it (HG-DAgger), a simulated one drives exactly what it wants, the scripted
expert's command (`data.expert`), which re-plans from whatever state the arm is in. The plan is any
`Callable[[Observation], Command]`; the joystick and the buttons are ignored, the plan sets the
gripper, and there is no control space.
"""

from __future__ import annotations

from collections.abc import Callable

from lilac_robot.control.base import ControllerStatus, ControlSpace, UserInput
from lilac_robot.robot.base import Command, Observation


class PlanController:
    """Sends `plan(observation)` every step."""

    def __init__(self, plan: Callable[[Observation], Command], name: str = "plan") -> None:
        self.plan = plan
        self.name = name

    def reset(self, observation: Observation) -> None:
        """Nothing to forget: the plan keeps its own state."""

    def step(self, user_input: UserInput, observation: Observation) -> Command:
        """The plan's command for `observation`; the input is ignored."""
        return self.plan(observation)

    def control_space(self, observation: Observation) -> ControlSpace | None:
        """None: the plan drives on its own."""
        return None

    def status(self) -> ControllerStatus:
        """The plan's name as the controller."""
        return ControllerStatus(controller=self.name)
