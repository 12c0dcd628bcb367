"""The scripted expert's episode as a session: `rollout` runs `data.expert.ScriptedExpert` through
`run_session`, the one loop people, simulated users and tests run on.

The expert drives through a `PlanController` (the arm follows `ScriptedExpert.act` every step)
with a scripted input source that stays neutral (z = 0, no buttons: the plan ignores it); every
command passes through a `SafetyFilter` around the backend. The episode ends at the task's verdict
(success or a failure, `world/tasks.py`; the task's time limit is one), or `SETTLE_S` of simulated
time after the expert finished its motion without success. (The expert lives in `data/`, below
the session loop, because demonstration generation uses it; its rollout is a session, so it lives here.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from itertools import repeat
from typing import Final

from lilac_robot.control.base import UserInput
from lilac_robot.control.plan import PlanController
from lilac_robot.data.expert import ScriptedExpert
from lilac_robot.errors import RobotFault
from lilac_robot.robot.base import Observation
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.session import run_session
from lilac_robot.world.tasks import TaskStatus

SETTLE_S: Final[float] = 2.0


@dataclass(frozen=True)
class RolloutResult:
    """Outcome of one expert episode: the task's verdict, control steps and simulated time (s)."""

    task_id: str
    seed: int
    success: bool
    failure_cause: str | None
    steps: int
    sim_time_s: float


def rollout(robot: SimRobot, task_id: str, seed: int, frame_callback: Callable[[SimRobot], None] | None = None) -> RolloutResult:
    """Run the expert on `robot` (a `SimRobot` built with `task=task_id`) from scene `seed`.

    `frame_callback(robot)` is called after every control step (e.g. to record video). Ctrl-C
    propagates after the session has stopped the robot; a robot fault is raised as `RobotFault`.
    """
    guarded = SafetyFilter(robot)
    observation = guarded.reset(seed)
    expert = ScriptedExpert(task_id, robot.control_rate_hz)
    expert.reset(observation)
    status = robot.task.evaluate(robot.world)
    if status.done:
        return _result(task_id, seed, status, 0, observation)
    settle_steps = int(SETTLE_S * robot.control_rate_hz)
    # The task's time limit ends the episode before this script runs out.
    neutral = ScriptedInput(repeat(UserInput(), math.ceil(robot.task.time_limit_s * robot.control_rate_hz) + settle_steps + 2))
    verdicts = [status]

    def until(_observation: Observation) -> str | None:
        nonlocal settle_steps
        verdicts.append(robot.task_status)
        if expert.done:
            settle_steps -= 1
            if settle_steps <= 0:
                return f"the expert finished its motion {SETTLE_S:g} s ago"
        return "the task has its verdict" if verdicts[-1].done else None

    on_step = None if frame_callback is None else (lambda _info: frame_callback(robot))
    session = run_session(guarded, PlanController(expert.act, "expert"), neutral, until=until, on_step=on_step)
    if session.outcome == "interrupted":
        raise KeyboardInterrupt
    if session.outcome == "robot-fault":
        raise RobotFault(session.reason)
    return _result(task_id, seed, verdicts[-1], session.steps, session.final_observation)


def _result(task_id: str, seed: int, status: TaskStatus, steps: int, observation: Observation) -> RolloutResult:
    return RolloutResult(
        task_id, seed, status.success, status.failure_cause or (None if status.success else "incomplete"), steps, observation.time_s
    )
