"""Latent-action controllers: the LILAC utterance stack, LILA replacement, no-language, rejections.

The stack logic is tested against a small deterministic model (`TableModel`) that this test
builds: it stands in for a trained `LatentActionRuntime` because the properties tested here
(which utterance's control space is in force, when it changes, how actions become twists) are
the controller's, and a fixed, known basis per intent makes them exactly checkable. The real
runtime is exercised in the session tests.
"""

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.control.latent import LatentActionController
from lilac_robot.errors import UserInputError
from lilac_robot.intents import alpha_label, correction_twist_base
from lilac_robot.language.exemplars import Neighbour
from lilac_robot.language.parser import ParseResult
from lilac_robot.robot.base import Observation

MODEL_RATE_HZ = 10.0
UTTERANCES = {
    "put the banana in the basket": "pick-banana",
    "pour the coffee": "pour-coffee",
    "go left": "left",
    "go up": "up",
    "lower the bowl": "lower-bowl",
}


class TableModel:
    """Deterministic stand-in: a fixed utterance table and a known (2, 6) basis per intent."""

    kind = "lilac"
    action_space = "ee-delta"
    control_rate_hz = MODEL_RATE_HZ

    def parse(self, text: str) -> ParseResult:
        if text in UTTERANCES:
            intent = UTTERANCES[text]
            return ParseResult(text, text, intent, 1.0, True, alpha_label(intent), "table", ())
        return ParseResult(
            text, "go left", "left", 0.2, False, None, "table", (Neighbour("go left", "left", 0.2), Neighbour("go up", "up", 0.1))
        )

    def basis(self, observation, parse):
        step = 0.01  # m per control step at full deflection
        if parse is None:
            return step * np.eye(6)[:2]
        if parse.intent in ("left", "up"):
            return step * np.stack([correction_twist_base(parse.intent), np.eye(6)[5]])
        # Instructions and in-between: grounded in the state (depends on the TCP position).
        toward = np.concatenate([-observation.ee_position_base, np.zeros(3)])
        return step * np.stack([toward / np.linalg.norm(toward), np.eye(6)[3]]) * (2.0 if parse.intent == "pour-coffee" else 1.0)

    def decode(self, observation, parse, z):
        return self.basis(observation, parse).T @ z


def _observation() -> Observation:
    return Observation(0.0, np.zeros(7), np.zeros(7), np.array([0.3, 0.0, 0.4]), np.array([0.0, 1.0, 0.0, 0.0]), 0.08)


def _run(controller, inputs):
    obs = _observation()
    return [controller.step(user_input, obs) for user_input in inputs], obs


def test_lilac_stack_push_takes_effect_next_step_and_end_correction_pops():
    model = TableModel()
    controller = LatentActionController(model, "lilac")
    obs = _observation()
    controller.reset(obs)
    z = np.array([1.0, 0.0])
    # No instruction yet: no control space, zero motion.
    assert controller.control_space(obs) is None
    assert not controller.step(UserInput(z=z, utterance="put the banana in the basket"), obs).twist_base.any()
    instruction_twist = model.decode(obs, model.parse("put the banana in the basket"), z) * MODEL_RATE_HZ
    np.testing.assert_allclose(controller.step(UserInput(z=z), obs).twist_base, instruction_twist)
    # The correction is parsed at this step; this step still uses the instruction's space.
    np.testing.assert_allclose(controller.step(UserInput(z=z, utterance="go left"), obs).twist_base, instruction_twist)
    np.testing.assert_allclose(controller.step(UserInput(z=z), obs).twist_base, [0, 0.1, 0, 0, 0, 0])
    status = controller.status()
    assert (status.instruction, status.correction, status.alpha) == ("put the banana in the basket", "go left", 0.0)
    # A second correction stacks on the first; end-correction pops back one level at a time.
    controller.step(UserInput(utterance="go up"), obs)
    np.testing.assert_allclose(controller.control_space(obs).twist(z), [0, 0, 0.1, 0, 0, 0])
    controller.step(UserInput(end_correction=True), obs)
    np.testing.assert_allclose(controller.control_space(obs).twist(z), [0, 0.1, 0, 0, 0, 0])
    controller.step(UserInput(end_correction=True), obs)
    np.testing.assert_allclose(controller.step(UserInput(z=z), obs).twist_base, instruction_twist)
    # End-correction never pops the instruction.
    controller.step(UserInput(end_correction=True), obs)
    assert controller.status().instruction == "put the banana in the basket"
    assert controller.status().correction is None


def test_lilac_in_between_pushes_but_a_new_instruction_replaces_the_stack():
    controller = LatentActionController(TableModel(), "lilac")
    _, obs = _run(controller, [UserInput(utterance="put the banana in the basket"), UserInput(utterance="lower the bowl")])
    assert [p.intent for p in controller.stack] == ["pick-banana", "lower-bowl"]
    controller.step(UserInput(utterance="pour the coffee"), obs)
    assert [p.intent for p in controller.stack] == ["pour-coffee"]
    assert controller.status().correction is None


def test_rejected_utterance_keeps_the_space_and_reports_closest_exemplars():
    controller = LatentActionController(TableModel(), "lilac")
    _, obs = _run(controller, [UserInput(utterance="put the banana in the basket")])
    before = controller.control_space(obs).basis_twist_base.copy()
    controller.step(UserInput(utterance="dance a little"), obs)
    np.testing.assert_array_equal(controller.control_space(obs).basis_twist_base, before)
    message = controller.status().message
    assert "dance a little" in message and '"go left" (0.20)' in message
    # The next accepted utterance clears the notice.
    controller.step(UserInput(utterance="go up"), obs)
    assert controller.status().message is None


def test_lila_replaces_the_utterance_and_has_no_end_correction():
    controller = LatentActionController(TableModel(), "lila")
    _, obs = _run(controller, [UserInput(utterance="put the banana in the basket"), UserInput(utterance="go left")])
    assert [p.intent for p in controller.stack] == ["left"]
    controller.step(UserInput(end_correction=True), obs)
    assert [p.intent for p in controller.stack] == ["left"]


def test_nolang_has_one_fixed_space_and_ignores_language():
    model = TableModel()
    controller = LatentActionController(model, "nolang")
    commands, obs = _run(controller, [UserInput(z=np.array([1.0, 0.0])), UserInput(z=np.array([1.0, 0.0]), utterance="go left")])
    np.testing.assert_allclose(commands[0].twist_base, [0.1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(controller.control_space(obs).twist(np.array([1.0, 0.0])), [0.1, 0, 0, 0, 0, 0])
    assert controller.stack == []


def test_gripper_toggle_and_bad_configuration():
    controller = LatentActionController(TableModel(), "lilac")
    commands, _ = _run(controller, [UserInput(gripper_toggle=True), UserInput(), UserInput(gripper_toggle=True)])
    assert [c.gripper for c in commands] == [1.0, 1.0, 0.0]
    with pytest.raises(UserInputError, match="unknown latent-action controller"):
        LatentActionController(TableModel(), "imitation")
    other_model = TableModel()
    other_model.action_space = "joint-velocity"
    with pytest.raises(UserInputError, match="ee-delta or joint-delta"):
        LatentActionController(other_model, "lilac")


class JointTableModel(TableModel):
    """A joint-space model (LILA's action space): a fixed (2, 7) basis of joint displacements per step."""

    action_space = "joint-delta"
    BASIS = np.array([[0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0.0]])

    def basis(self, observation, parse):
        return self.BASIS


def test_a_joint_space_model_offers_the_twist_view_of_its_basis():
    from lilac_robot.robot.kinematics import tcp_jacobian

    controller = LatentActionController(JointTableModel(), "lila")
    observation = _observation()
    controller.reset(observation)
    controller.step(UserInput(utterance="pour the coffee"), observation)  # the space holds from the next step on
    command = controller.step(UserInput(z=np.array([0.5, -1.0])), observation)
    joint_velocities = JointTableModel.BASIS.T @ np.array([0.5, -1.0]) * MODEL_RATE_HZ
    np.testing.assert_allclose(command.joint_velocities, joint_velocities)  # what the robot is sent
    np.testing.assert_allclose(command.twist_base, tcp_jacobian(observation.joint_positions) @ joint_velocities)  # its twist view
    assert controller.step(UserInput(), observation).joint_velocities.tolist() == [0.0] * 7  # the stick at centre


def test_a_session_drives_the_simulated_arm_with_a_joint_space_model_through_the_joint_velocity_path():
    from lilac_robot.robot.safety import SafetyFilter
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.teleop.input import ScriptedInput
    from lilac_robot.teleop.session import run_session

    robot = SafetyFilter(SimRobot(control_rate_hz=MODEL_RATE_HZ))
    start = robot.reset(0).joint_positions
    inputs = [UserInput(utterance="pour the coffee")] + [UserInput(z=np.array([1.0, 0.0]))] * 5
    run_session(robot, LatentActionController(JointTableModel(), "lila"), ScriptedInput(inputs))
    moved = robot.observe().joint_positions - start
    assert moved[0] == pytest.approx(5 * JointTableModel.BASIS[0, 0], abs=0.01)  # joint 1 turned 5 steps of 0.02 rad
    assert np.all(np.abs(moved[1:]) < 0.01)


class CountingTableModel(TableModel):
    def __init__(self):
        self.basis_calls = 0

    def basis(self, observation, parse):
        self.basis_calls += 1
        return super().basis(observation, parse)


def test_the_step_applies_the_control_space_computed_for_the_same_observation():
    model = CountingTableModel()
    controller = LatentActionController(model, "lilac")
    obs = _observation()
    controller.step(UserInput(utterance="put the banana in the basket"), obs)
    z = np.array([0.3, -0.7])
    for _ in range(3):  # as the session loop does: control space for the input source, then the step
        space = controller.control_space(obs)
        np.testing.assert_array_equal(controller.step(UserInput(z=z), obs).twist_base, space.twist(z))
    assert model.basis_calls == 1
    moved = Observation(0.1, np.zeros(7), np.zeros(7), np.array([0.5, 0.1, 0.3]), np.array([0.0, 1.0, 0.0, 0.0]), 0.08)
    twist = controller.step(UserInput(z=z), moved).twist_base
    assert model.basis_calls == 2  # a new observation is a new control space
    np.testing.assert_allclose(twist, TableModel.basis(model, moved, controller.active_parse).T @ z * MODEL_RATE_HZ)
