"""The task's own verdict ends a session: real MuJoCo physics and the real success/failure checks
of `world/tasks.py`. The scenes are staged (the banana is put where a person would have carried
it) so the tests take a second instead of a minute of teleoperation."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.endings import first_ending, task_ending, task_report, time_limit_ending
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.log import SessionLogWriter, read_session_log
from lilac_robot.teleop.session import run_session

SEED = 4


@pytest.fixture(scope="module")
def backend():
    return SimRobot(control_rate_hz=10.0, task="pick-banana")


def _lift_banana_to(backend, position_base):
    """Put the banana, at rest, at `position_base` (as if the person had just let go of it there)."""
    world = backend.world
    joint = world.model.joint("banana_free")
    world.data.qpos[joint.qposadr[0] : joint.qposadr[0] + 3] = position_base
    world.data.qvel[joint.dofadr[0] : joint.dofadr[0] + 6] = 0.0
    mujoco.mj_forward(world.model, world.data)


def _run(backend, tmp_path, seconds=3.0):
    robot = SafetyFilter(backend)
    log = SessionLogWriter(tmp_path / "task.jsonl", {"controller": "endeff", "task": "pick-banana"})
    start = robot.observe()
    until = first_ending([task_ending(backend), time_limit_ending(start.time_s, seconds)])
    script = ScriptedInput([UserInput()] * 100)
    result = run_session(robot, EndEffectorController(), script, log=log, until=until, end_fields=lambda: task_report(backend))
    log.close()
    return result, read_session_log(tmp_path / "task.jsonl")


def test_banana_dropped_into_the_basket_ends_the_session_as_a_success(backend, tmp_path):
    backend.reset(SEED)
    basket = backend.world.object_pose("basket")[0]
    _lift_banana_to(backend, basket + np.array([0.0, 0.0, 0.08]))
    result, session = _run(backend, tmp_path)
    assert result.outcome == "done", result
    assert result.reason.startswith("task pick-banana succeeded after ") and result.reason.endswith(" s")
    assert len(result.reason.splitlines()) == 1 and result.steps < 30  # before the 3 s time limit
    assert session.end["outcome"] == "done" and session.end["reason"] == result.reason
    assert session.end["task"] == {"task_id": "pick-banana", "success": True, "failure_cause": None}
    assert len(session.steps) == result.steps


def test_banana_dropped_beside_the_basket_ends_the_session_as_a_failure(backend, tmp_path):
    backend.reset(SEED)
    basket = backend.world.object_pose("basket")[0]
    banana = backend.world.object_pose("banana")[0]
    away_xy = banana[:2] + 0.15 * (banana[:2] - basket[:2]) / np.linalg.norm(banana[:2] - basket[:2])  # on the table, off the basket
    _lift_banana_to(backend, np.array([away_xy[0], away_xy[1], banana[2] + 0.10]))
    result, session = _run(backend, tmp_path)
    assert (result.outcome, result.reason.split(" after ")[0]) == ("done", "task pick-banana failed (object-dropped)")
    assert session.end["task"] == {"task_id": "pick-banana", "success": False, "failure_cause": "object-dropped"}


def test_an_unfinished_task_is_logged_as_such_when_the_time_limit_ends_the_session(backend, tmp_path):
    backend.reset(SEED)
    result, session = _run(backend, tmp_path, seconds=0.5)
    assert (result.outcome, result.reason, result.steps) == ("done", "the 0.5 s time limit was reached", 5)
    assert session.end["task"] == {"task_id": "pick-banana", "success": False, "failure_cause": None}
