# Exercised by tests/test_session_task.py
"""Checks that end a session early: the task's own success/failure verdict and a time limit.

Each check is an `until(observation) -> reason | None` for `run_session`: it returns a one-line
reason once the session should end with outcome `done`. `task_ending` reads the verdict the
simulated backend computes after every command (`SimRobot.task_status`, see `world/tasks.py`):
the first step at which the task has succeeded or failed ends the session.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from lilac_robot.robot.base import Observation

if TYPE_CHECKING:
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.tasks import TaskStatus

EndCheck = Callable[[Observation], "str | None"]


def task_ending(backend: SimRobot) -> EndCheck:
    """A check returning "task T succeeded after S s" or "task T failed (cause) after S s".

    S is the simulated time since the task was reset, s.
    """
    task = backend.task
    if task is None:
        raise ValueError("task_ending needs a backend that was given a task")

    def check(observation: Observation) -> str | None:
        status = backend.task_status
        if not status.done:
            return None
        elapsed_s = task.elapsed_s(backend.world)
        verdict = "succeeded" if status.success else f"failed ({status.failure_cause})"
        return f"task {task.task_id} {verdict} after {elapsed_s:.1f} s"

    return check


def task_report(backend: SimRobot, status: TaskStatus | None = None) -> dict[str, Any]:
    """The task's verdict so far (or `status`, a verdict taken earlier) as JSON for the session log's end record."""
    status = backend.task_status if status is None else status
    return {"task": {"task_id": backend.task.task_id, "success": bool(status.success), "failure_cause": status.failure_cause}}


def time_limit_ending(start_time_s: float, limit_s: float) -> EndCheck:
    """A check that ends the session once `limit_s` seconds of robot time have passed since `start_time_s`."""

    def check(observation: Observation) -> str | None:
        return f"the {limit_s:g} s time limit was reached" if observation.time_s - start_time_s >= limit_s else None

    return check


def first_ending(checks: list[EndCheck]) -> EndCheck | None:
    """One check asking each of `checks` in order (the first reason wins); None for no checks."""
    if not checks:
        return None

    def check(observation: Observation) -> str | None:
        for one in checks:
            if (reason := one(observation)) is not None:
                return reason
        return None

    return check
