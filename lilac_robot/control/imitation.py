"""Language-conditioned imitation: the policy acts on its own; utterances re-condition it.

The policy `act(observation, parse) -> (action, gripper)` returns an `ee-delta` action over one
model control period, which becomes twist_base = action * f_model (m/s, rad/s). Before the first
accepted utterance the robot holds still. Each accepted utterance replaces the conditioning; a
rejected one leaves it as it was. The joystick is ignored; the person stops the policy with the
stop button (the session loop halts the robot). The gripper follows the policy until the person
presses the gripper button: from then on it is theirs to toggle for the rest of the episode.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from lilac_robot.control.base import Command, ControllerStatus, ControlSpace, UserInput
from lilac_robot.control.gripper import GripperToggle
from lilac_robot.control.latent import ParseLike, describe_closest
from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import TWIST_DIM, Observation


class ImitationPolicy(Protocol):
    """The part of `ImitationRuntime` a controller uses."""

    action_space: str
    control_rate_hz: float

    def parse(self, text: str) -> ParseLike: ...

    def act(self, observation: Observation, parse: ParseLike) -> tuple[np.ndarray, float]: ...


class ImitationController:
    """Runs an imitation policy conditioned on the latest accepted utterance."""

    name = "imitation"

    def __init__(self, policy: ImitationPolicy) -> None:
        if policy.action_space != "ee-delta":
            raise UserInputError(
                f"teleoperation needs a run trained on ee-delta actions, this one uses {policy.action_space}; train with --action-space ee-delta"
            )
        self.policy = policy
        self.parse: ParseLike | None = None
        self.rejected: ParseLike | None = None
        self.last_parse: ParseLike | None = None
        """The parse of the utterance given at the latest step (None if that step had none)."""
        self._gripper = GripperToggle()
        self._gripper_manual = False

    def reset(self, observation: Observation) -> None:
        """Forget the conditioning utterance; the gripper returns to the policy."""
        self.parse = None
        self.rejected = None
        self.last_parse = None
        self._gripper.reset()
        self._gripper_manual = False

    def step(self, user_input: UserInput, observation: Observation) -> Command:
        """Act with the current conditioning, then apply this step's utterance (effective next step)."""
        if user_input.gripper_toggle:
            self._gripper_manual = True
        if self.parse is None:
            twist_base, policy_gripper = np.zeros(TWIST_DIM), self._gripper.command
        else:
            action, policy_gripper = self.policy.act(observation, self.parse)
            twist_base = np.asarray(action, dtype=float) * float(self.policy.control_rate_hz)
        if self._gripper_manual:
            gripper = self._gripper.update(user_input.gripper_toggle)
        else:
            gripper = self._gripper.command = float(policy_gripper)
        self.last_parse = None
        if user_input.utterance is not None and user_input.utterance.strip():
            parse = self.last_parse = self.policy.parse(user_input.utterance.strip())
            if parse.accepted:
                self.parse, self.rejected = parse, None
            else:
                self.rejected = parse
        return Command(twist_base=twist_base, gripper=gripper)

    def control_space(self, observation: Observation) -> ControlSpace | None:
        """None: the policy acts on its own."""
        return None

    def status(self) -> ControllerStatus:
        """The conditioning utterance, its exemplar and any rejected utterance."""
        message = None
        if self.rejected is not None:
            message = f'not understood: "{self.rejected.utterance}"; closest: {describe_closest(self.rejected.closest)}'
        elif self.parse is None:
            message = "type an instruction"
        return ControllerStatus(
            controller=self.name,
            instruction=self.parse.utterance if self.parse else None,
            exemplar=self.parse.exemplar if self.parse else None,
            alpha=float(self.parse.alpha) if self.parse else None,
            message=message,
        )
