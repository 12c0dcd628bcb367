"""Imitation control: acts on its own once conditioned, re-conditions on language, gripper hand-over.

`GoalPolicy` is a deterministic stand-in for a trained `ImitationRuntime`, built here because what
is tested is the controller's bookkeeping (conditioning, rejection, gripper ownership), which a
known policy makes exactly checkable.
"""

import numpy as np

from lilac_robot.control.base import UserInput
from lilac_robot.control.imitation import ImitationController
from lilac_robot.language.exemplars import Neighbour
from lilac_robot.language.parser import ParseResult
from lilac_robot.robot.base import Observation

GOALS = {"go left": np.array([0.0, 0.01, 0, 0, 0, 0]), "go up": np.array([0, 0, 0.01, 0, 0, 0])}


class GoalPolicy:
    action_space = "ee-delta"
    control_rate_hz = 10.0

    def parse(self, text):
        return ParseResult(text, text, text, 1.0 if text in GOALS else 0.1, text in GOALS, 0.0, "table", (Neighbour("go up", "up", 0.1),))

    def act(self, observation, parse):
        return GOALS[parse.utterance], 1.0 if parse.utterance == "go up" else 0.0


def test_imitation_acts_once_conditioned_and_ignores_the_joystick():
    controller = ImitationController(GoalPolicy())
    obs = Observation(0.0, np.zeros(7), np.zeros(7), np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08)
    controller.reset(obs)
    assert controller.control_space(obs) is None
    assert not controller.step(UserInput(z=np.ones(2), utterance="go left"), obs).twist_base.any()
    np.testing.assert_allclose(controller.step(UserInput(z=np.ones(2)), obs).twist_base, [0, 0.1, 0, 0, 0, 0])
    controller.step(UserInput(utterance="jump"), obs)  # rejected: conditioning unchanged
    assert controller.status().instruction == "go left" and "jump" in controller.status().message
    controller.step(UserInput(utterance="go up"), obs)
    command = controller.step(UserInput(), obs)
    np.testing.assert_allclose(command.twist_base, [0, 0, 0.1, 0, 0, 0])
    assert command.gripper == 1.0  # the policy's gripper
    # The person's gripper button takes the gripper over from the policy.
    assert controller.step(UserInput(gripper_toggle=True), obs).gripper == 0.0
    assert controller.step(UserInput(), obs).gripper == 0.0
