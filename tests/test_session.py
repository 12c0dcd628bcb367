"""The session loop on the real simulated robot (MuJoCo + mink IK) behind the real safety filter:
commands reach the arm, no input holds still, every way of ending stops the robot first and leaves
a complete log, a torn log line is tolerated, and a logged session replays to the same commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.errors import RobotFault, UserInputError
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.input import InputDeviceLost, ScriptedInput
from lilac_robot.teleop.live import LiveSession, SessionOptions
from lilac_robot.teleop.log import SessionLogWriter, read_session_log
from lilac_robot.teleop.replay import replay_session
from lilac_robot.teleop.session import run_session
from lilac_robot.world.scene import World

SEED = 3


@pytest.fixture(scope="module")
def world():
    return World(SEED)


def _robot(world, rate_hz=10.0):
    robot = SafetyFilter(SimRobot(world=world, control_rate_hz=rate_hz))
    robot.reset(SEED)
    return robot


def _header():
    options = SessionOptions(
        controller="endeff", run=None, robot="sim", host=None, input_device="scripted", gamepad_config=None, task=None,
        seed=SEED, control_rate_hz=10.0, linear_speed_mps=0.1, angular_speed_radps=0.5, log_path=None,
    )  # fmt: skip
    return LiveSession(options).header(SafetyLimits())


def _script():
    forward, right = np.array([0.0, 1.0]), np.array([1.0, 0.0])
    return (
        [UserInput(z=forward)] * 8
        + [UserInput(z=right, gripper_toggle=True)] * 1
        + [UserInput(z=right)] * 4
        + [UserInput(z=forward, cycle_mode=True)]  # [z, roll]: stick up moves up
        + [UserInput(z=forward)] * 5
        + [UserInput()] * 3
        + [UserInput(stop=True)]
    )


def test_session_moves_the_arm_logs_every_step_and_replays_exactly(world, tmp_path):
    robot = _robot(world)
    controller = EndEffectorController()
    start = robot.observe()
    controller.reset(start)
    log_path = tmp_path / "session.jsonl"
    log = SessionLogWriter(log_path, _header())
    result = run_session(robot, controller, ScriptedInput(_script()), log=log)
    log.close()
    assert (result.outcome, result.steps) == ("stopped", len(_script()))
    moved = result.final_observation.ee_position_base - start.ee_position_base
    # 0.8 s forward at 0.1 m/s, 0.5 s right, 0.5 s up (the IK tracks with a short lag).
    np.testing.assert_allclose(moved, [0.08, -0.05, 0.05], atol=0.012)
    assert controller.mode_switches == 1
    assert result.final_observation.gripper_width < 0.07  # closing after the toggle
    np.testing.assert_array_equal(robot.last_twist_base, np.zeros(6))  # stopped on the way out

    session = read_session_log(log_path)
    assert session.end["outcome"] == "stopped" and not session.torn_tail
    assert len(session.steps) == len(_script())
    first = session.steps[0]
    assert first["command"]["twist_base"] == [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert first["sent"] == first["command"]  # inside every safety limit: passed unchanged
    assert first["control_space"]["label"] == "mode [x, y]"
    assert set(first["timing_ms"]) == {"input", "controller", "robot", "observe"}
    assert session.steps[13]["status"]["mode"] == "[z, roll]"
    logged_inputs = session.inputs()
    assert logged_inputs[8].gripper_toggle and logged_inputs[13].cycle_mode and logged_inputs[-1].stop
    np.testing.assert_array_equal(logged_inputs[9].z, [1.0, 0.0])

    report = replay_session(session)
    assert report.identical, report
    assert report.commands_compared == len(_script()) - 1  # the stop step sends no controller command

    # The comparison is exact: one altered logged command is found at its step.
    lines = log_path.read_text().splitlines()
    record = json.loads(lines[6])
    record["command"]["twist_base"][0] += 1e-12
    lines[6] = json.dumps(record)
    log_path.write_text("\n".join(lines) + "\n")
    tampered = replay_session(read_session_log(log_path))
    assert (tampered.mismatches, tampered.first_mismatch_step) == (1, record["step"])


def test_no_input_holds_the_arm_still(world):
    robot = _robot(world)
    start = robot.observe()
    result = run_session(robot, EndEffectorController(), ScriptedInput([UserInput()] * 10))
    assert result.outcome == "finished"
    np.testing.assert_allclose(result.final_observation.ee_position_base, start.ee_position_base, atol=2e-4)


class _LosingSource:
    """A device that works for `steps` polls and then is unplugged (raises like the gamepad does)."""

    def __init__(self, steps, error):
        self.steps, self.error = steps, error

    def poll(self, observation, control_space):
        if self.steps == 0:
            raise self.error
        self.steps -= 1
        return UserInput(z=np.array([0.0, 1.0]))

    def close(self):
        pass


@pytest.mark.parametrize(
    ("error", "outcome", "reason"),
    [
        (InputDeviceLost("the gamepad 'pad' was disconnected"), "device-lost", "input device lost"),
        (KeyboardInterrupt(), "interrupted", "Ctrl-C"),
    ],
)
def test_lost_device_and_ctrl_c_stop_the_robot_then_end_with_a_reason(world, tmp_path, error, outcome, reason):
    robot = _robot(world)
    log = SessionLogWriter(tmp_path / "s.jsonl", _header())
    result = run_session(robot, EndEffectorController(), _LosingSource(4, error), log=log)
    log.close()
    assert result.outcome == outcome and reason in result.reason
    np.testing.assert_array_equal(robot.last_twist_base, np.zeros(6))
    session = read_session_log(tmp_path / "s.jsonl")
    assert session.end["outcome"] == outcome and len(session.steps) == 4


class _FaultingSim(SimRobot):
    """The simulated arm with a reflex error at its `fault_at`-th command.

    Stands in for a hardware reflex, which the simulator has no notion of; the real libfranka
    path is tested in tests/integration/test_session_franka.py against franky-sim.
    """

    fault_at = 5

    def command(self, twist_base, gripper):
        self.fault_at -= 1
        if self.fault_at < 0:
            raise RobotFault("cartesian reflex: the robot stopped")
        super().command(twist_base, gripper)


def test_robot_fault_ends_the_session_with_an_intact_log(world, tmp_path):
    robot = SafetyFilter(_FaultingSim(world=world))
    robot.reset(SEED)
    log = SessionLogWriter(tmp_path / "s.jsonl", _header())
    result = run_session(robot, EndEffectorController(), ScriptedInput([UserInput(z=np.array([0.0, 1.0]))] * 20), log=log)
    log.close()
    assert result.outcome == "robot-fault" and "cartesian reflex" in result.reason
    session = read_session_log(tmp_path / "s.jsonl")
    assert len(session.steps) == 5 and session.end["reason"] == result.reason


def test_torn_last_line_is_tolerated_and_damage_elsewhere_is_not(world, tmp_path):
    robot = _robot(world)
    path = tmp_path / "s.jsonl"
    log = SessionLogWriter(path, _header())
    run_session(robot, EndEffectorController(), ScriptedInput([UserInput(z=np.array([1.0, 0.0]))] * 3), log=log)
    log.close()
    text = path.read_text()
    path.write_text(text[: len(text) - 25])  # the process died mid-write of the end record
    session = read_session_log(path)
    assert session.torn_tail and session.end is None and len(session.steps) == 3
    lines = text.splitlines(keepends=True)
    path.write_text(lines[0] + lines[1][:40] + "\n" + "".join(lines[2:]))
    with pytest.raises(Exception, match="line 2 is not valid JSON"):
        read_session_log(path)


def _edited_log(world, tmp_path, header_changes):
    """A short real session's log with its header's fields replaced by `header_changes`."""
    robot = _robot(world)
    path = tmp_path / "s.jsonl"
    log = SessionLogWriter(path, _header())
    run_session(robot, EndEffectorController(), ScriptedInput([UserInput(z=np.array([0.0, 1.0]))] * 4 + [UserInput(stop=True)]), log=log)
    log.close()
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    header.update(header_changes)
    lines[0] = json.dumps(header)
    path.write_text("\n".join(lines) + "\n")
    return read_session_log(path)


RAISED_LIMITS = {
    "max_linear_speed": 5.0, "max_angular_speed": 50.0, "workspace_min_base": [-5.0, -5.0, -5.0],
    "workspace_max_base": [5.0, 5.0, 5.0], "geometry_margin_m": 0.0, "command_timeout_s": 100.0,
    "max_joint_speed_fraction": 2.0, "joint_limit_margin_rad": 0.0,
}  # fmt: skip


def test_replay_takes_the_limits_from_the_code_not_from_an_edited_log(world, tmp_path, monkeypatch):
    from lilac_robot.teleop import factory

    used = []

    class RecordingFilter(SafetyFilter):
        def __init__(self, robot, limits=None, **kwargs):
            super().__init__(robot, limits, **kwargs)
            used.append(self.limits)

    monkeypatch.setattr(factory, "SafetyFilter", RecordingFilter)
    session = _edited_log(world, tmp_path, {"safety_limits": RAISED_LIMITS})
    report = replay_session(session)
    assert used == [SafetyLimits()]
    assert report.identical  # the commands were inside the real limits anyway
    assert set(report.logged_limits_ignored) == set(RAISED_LIMITS)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"safety_limits": RAISED_LIMITS, "linear_speed_mps": 2.0}, r"linear speed must be in \(0, 0.25\]"),
        ({"angular_speed_radps": 3.0}, r"angular speed must be in \(0, 1\]"),
        ({"linear_speed_mps": "fast"}, "linear_speed_mps 'fast', not a finite number"),
    ],
)
def test_replay_refuses_speeds_beyond_the_codes_limits(world, tmp_path, changes, message):
    session = _edited_log(world, tmp_path, changes)
    with pytest.raises(UserInputError, match=message):
        replay_session(session)
