"""End-effector control: the mode cycle, the stick-to-twist map, counted switches, gripper toggle."""

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import Observation


def _observation() -> Observation:
    return Observation(0.0, np.zeros(7), np.zeros(7), np.array([0.4, 0.0, 0.3]), np.array([0.0, 1.0, 0.0, 0.0]), 0.08)


def test_modes_cycle_and_drive_the_named_dimensions():
    controller = EndEffectorController(linear_speed_mps=0.1, angular_speed_radps=0.5)
    obs = _observation()
    controller.reset(obs)
    up_right = np.array([1.0, 1.0])
    # [x, y]: stick up -> forward (+x), stick right -> right (-y).
    np.testing.assert_allclose(controller.step(UserInput(z=up_right), obs).twist_base, [0.1, -0.1, 0, 0, 0, 0])
    # [z, roll]: stick up -> +z, stick right -> +roll; the switch takes effect in the same step.
    np.testing.assert_allclose(controller.step(UserInput(z=up_right, cycle_mode=True), obs).twist_base, [0, 0, 0.1, 0.5, 0, 0])
    assert controller.mode == "[z, roll]"
    # [pitch, yaw]: stick up -> +pitch, stick right -> clockwise yaw (-wz).
    np.testing.assert_allclose(controller.step(UserInput(z=up_right, cycle_mode=True), obs).twist_base, [0, 0, 0, 0, 0.5, -0.5])
    controller.step(UserInput(cycle_mode=True), obs)
    assert controller.mode == "[x, y]"
    assert controller.mode_switches == 3
    assert controller.status().mode == "[x, y]"


def test_control_space_matches_the_command_and_zero_input_is_zero_motion():
    controller = EndEffectorController()
    obs = _observation()
    z = np.array([0.3, -0.7])
    command = controller.step(UserInput(z=z), obs)
    np.testing.assert_allclose(controller.control_space(obs).twist(z), command.twist_base)
    np.testing.assert_array_equal(controller.step(UserInput(), obs).twist_base, np.zeros(6))


def test_gripper_toggles_and_reset_clears_modes():
    controller = EndEffectorController()
    obs = _observation()
    assert controller.step(UserInput(gripper_toggle=True), obs).gripper == 1.0
    assert controller.step(UserInput(), obs).gripper == 1.0
    assert controller.step(UserInput(gripper_toggle=True, cycle_mode=True), obs).gripper == 0.0
    controller.reset(obs)
    assert (controller.mode, controller.mode_switches) == ("[x, y]", 0)


@pytest.mark.parametrize("speed", [0.0, -0.1, 0.6])
def test_speed_outside_the_safety_limit_is_rejected(speed):
    with pytest.raises(UserInputError, match="linear speed"):
        EndEffectorController(linear_speed_mps=speed, max_linear_speed_mps=0.5)
