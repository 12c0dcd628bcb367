"""A teleoperation session on FrankaRobot over the real libfranka protocol against franky-sim:
the server killed mid-motion makes the session stop with a clear error and an intact log."""

from __future__ import annotations

import numpy as np
import pytest
from test_franka import start_server

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.robot.franka import FrankaRobot
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.teleop.log import SessionLogWriter, read_session_log
from lilac_robot.teleop.session import run_session

pytestmark = pytest.mark.xdist_group("franky")

KILL_AT_STEP = 8
MAX_STEPS = 40


class _ForwardThenKill:
    """Stick forward every step; at `KILL_AT_STEP` the robot's server dies (a crash, a pulled cable)."""

    def __init__(self, server):
        self.server, self.polls = server, 0

    def poll(self, observation, control_space):
        if self.polls == KILL_AT_STEP:
            self.server.kill()
        self.polls += 1
        return UserInput(z=np.array([0.0, 0.5]))

    def close(self):
        pass


def test_server_killed_mid_motion_stops_the_session_with_a_clear_error_and_an_intact_log(tmp_path):
    server = start_server()
    try:
        robot = SafetyFilter(FrankaRobot(server.host, control_rate_hz=10.0))
        log = SessionLogWriter(tmp_path / "franka.jsonl", {"controller": "endeff", "robot": "franka", "host": server.host})
        try:
            result = run_session(robot, EndEffectorController(), _ForwardThenKill(server), log=log, max_steps=MAX_STEPS)
        finally:
            log.close()
            robot.close()
    finally:
        server.kill()
    assert result.outcome == "robot-fault", result
    assert result.reason.startswith("robot fault: ") and len(result.reason.splitlines()) == 1
    assert KILL_AT_STEP <= result.steps < MAX_STEPS
    session = read_session_log(tmp_path / "franka.jsonl")
    assert not session.torn_tail and session.end["outcome"] == "robot-fault" and session.end["reason"] == result.reason
    assert len(session.steps) == result.steps
    moving = session.steps[KILL_AT_STEP - 1]
    assert moving["sent"]["twist_base"][0] == pytest.approx(0.05)  # it was moving when the server died
