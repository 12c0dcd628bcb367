"""The expert's episode runs through the session loop (real MuJoCo): it takes the same steps as
the expert stepping the robot by hand, ends stopped, and lets Ctrl-C through."""

from __future__ import annotations

import numpy as np
import pytest

from lilac_robot.data.expert import ScriptedExpert
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.expert_session import rollout
from lilac_robot.world.scene import World


@pytest.fixture(scope="module")
def world() -> World:
    return World(0)


def _by_hand(robot: SimRobot, task_id: str, seed: int) -> tuple[int, float, bool]:
    """(steps, simulated time, success) of the expert driving `robot` without the session loop."""
    guarded = SafetyFilter(robot)
    observation = guarded.reset(seed)
    expert = ScriptedExpert(task_id, robot.control_rate_hz)
    expert.reset(observation)
    steps, settle = 0, int(2.0 * robot.control_rate_hz)
    while not robot.task_status.done and settle > 0:
        command = expert.act(observation)
        guarded.command(command.twist_base, command.gripper)
        observation = guarded.observe()
        steps += 1
        settle -= expert.done
    return steps, observation.time_s, bool(robot.task_status.success)


@pytest.mark.parametrize("task_id", ["pick-banana", "pour-cereal"])
def test_the_session_adds_no_step_to_the_experts_episode(world: World, task_id: str) -> None:
    robot = SimRobot(world, task=task_id)
    frames: list[float] = []
    result = rollout(robot, task_id, 11, frame_callback=lambda r: frames.append(r.world.time_s))
    assert result.success, result.failure_cause
    assert (result.steps, result.sim_time_s, result.success) == _by_hand(robot, task_id, 11)
    assert len(frames) == result.steps and frames[-1] == pytest.approx(result.sim_time_s)


class _RecordingRobot(SimRobot):
    """The real simulated robot, keeping every twist it was commanded."""

    def __init__(self, world: World, task: str) -> None:
        super().__init__(world, task=task)
        self.sent: list[np.ndarray] = []

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        self.sent.append(np.array(twist_base, dtype=float))
        super().command(twist_base, gripper)


def test_the_episode_ends_with_the_arm_stopped_and_ctrl_c_propagates(world: World) -> None:
    robot = _RecordingRobot(world, "pick-banana")
    result = rollout(robot, "pick-banana", 12)
    assert len(robot.sent) == result.steps + 1  # the expert's steps, then the session's stop
    assert np.any(robot.sent[-2] != 0.0) and np.all(robot.sent[-1] == 0.0)
    robot.sent.clear()
    steps: list[int] = []

    def interrupt(_robot: SimRobot) -> None:
        steps.append(1)
        if len(steps) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rollout(robot, "pick-banana", 12, frame_callback=interrupt)
    assert len(steps) == 5 and len(robot.sent) == 6 and np.all(robot.sent[-1] == 0.0)
