"""The session loop: one controller at a fixed rate, every command through the safety filter.

Per control step t (period dt = 1 / robot.control_rate_hz, 10 Hz by default, at most 100 Hz):

    space_t   = controller.control_space(obs_t)
    input_t   = source.poll(obs_t, space_t)        (a person's device or a simulated user)
    command_t = controller.step(input_t, obs_t)
    robot.command(command_t)                       (robot is a SafetyFilter around the backend)
    obs_t+1   = robot.observe()

No input means z = 0, i.e. zero velocity. The session ends on the stop button, a finished input
script, an `until(obs)` check returning a reason, `max_steps`, a lost input device, a `RobotFault`
or Ctrl-C; in every case the robot is commanded to stop (zero twist, gripper held) before the
session returns, and the end record of the log states the one-line reason. With `pace_wall_clock`
(default: the backend's `realtime`) each step starts dt after the previous one in wall time;
otherwise the simulated backend's own clock advances by dt per command and the loop runs flat out.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from lilac_robot.control.base import Controller, UserInput
from lilac_robot.errors import RobotFault
from lilac_robot.robot.base import TWIST_DIM, Command, Observation
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.teleop.input import InputDeviceLost, InputFinished, InputSource
from lilac_robot.teleop.log import (
    SessionLogWriter,
    command_to_json,
    control_space_to_json,
    observation_to_json,
    parse_to_json,
    status_to_json,
    user_input_to_json,
)

logger = logging.getLogger(__name__)

MAX_RATE_HZ = 100.0
Outcome = Literal["stopped", "finished", "done", "max-steps", "device-lost", "robot-fault", "interrupted"]


@dataclass(frozen=True)
class StepInfo:
    """What happened in one step, handed to `on_step` (viewers, recorders, simulated users)."""

    step: int
    observation: Observation
    user_input: UserInput
    command: Command
    next_observation: Observation


@dataclass(frozen=True)
class SessionResult:
    """How a session ended: `outcome` (machine-readable), `reason` (one line for a person)."""

    outcome: Outcome
    reason: str
    steps: int
    final_observation: Observation


def run_session(
    robot: SafetyFilter,
    controller: Controller,
    source: InputSource,
    *,
    log: SessionLogWriter | None = None,
    max_steps: int | None = None,
    until: Callable[[Observation], str | None] | None = None,
    on_step: Callable[[StepInfo], None] | None = None,
    pace_wall_clock: bool | None = None,
    end_fields: Callable[[], dict[str, Any]] | None = None,
) -> SessionResult:
    """Run the loop of the module docstring from the robot's current state; see `SessionResult`.

    The caller resets robot and controller and closes robot, source and log afterwards; the
    session only stops the robot. `RobotFault`, `InputDeviceLost` and Ctrl-C are caught and become
    the result's outcome; other exceptions (bugs) propagate after the robot has been stopped.
    `end_fields()` adds entries to the log's end record (e.g. the task's verdict).
    """
    if not isinstance(robot, SafetyFilter):
        raise TypeError("run_session needs the robot wrapped in a SafetyFilter: every command passes through it")
    rate_hz = float(robot.control_rate_hz)
    if not 0 < rate_hz <= MAX_RATE_HZ:
        raise ValueError(f"control rate {rate_hz} Hz is outside (0, {MAX_RATE_HZ:g}] Hz")
    period_s = 1.0 / rate_hz
    pace = robot.realtime if pace_wall_clock is None else pace_wall_clock
    observation = robot.observe()
    step = 0
    outcome: Outcome
    next_start = time.perf_counter()
    try:
        while True:
            if max_steps is not None and step >= max_steps:
                outcome, reason = "max-steps", f"reached the step limit of {max_steps} steps"
                break
            t_start = time.perf_counter()
            space = controller.control_space(observation)
            try:
                user_input = source.poll(observation, space)
            except InputFinished as finished:
                outcome, reason = "finished", str(finished)
                break
            t_input = time.perf_counter()
            if user_input.stop:
                _log_step(
                    log,
                    step,
                    observation,
                    user_input,
                    None,
                    controller,
                    space,
                    robot,
                    observation,
                    (t_start, t_input, t_input, t_input, t_input),
                )
                outcome, reason = "stopped", "the stop button was pressed"
                step += 1
                break
            command = controller.step(user_input, observation)
            t_control = time.perf_counter()
            if command.joint_velocities is not None:
                robot.command_joint_velocity(command.joint_velocities, command.gripper)
            else:
                robot.command(command.twist_base, command.gripper)
            t_robot = time.perf_counter()
            next_observation = robot.observe()
            t_observe = time.perf_counter()
            _log_step(
                log,
                step,
                observation,
                user_input,
                command,
                controller,
                space,
                robot,
                next_observation,
                (t_start, t_input, t_control, t_robot, t_observe),
            )
            if on_step is not None:
                on_step(StepInfo(step, observation, user_input, command, next_observation))
            observation = next_observation
            step += 1
            if until is not None and (done_reason := until(observation)) is not None:
                outcome, reason = "done", done_reason
                break
            if pace:
                next_start += period_s
                delay = next_start - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_start = time.perf_counter()  # fell behind: do not try to catch up with a burst
    except InputDeviceLost as lost:
        outcome, reason = "device-lost", f"input device lost: {lost}"
    except RobotFault as fault:
        outcome, reason = "robot-fault", f"robot fault: {fault}"
    except KeyboardInterrupt:
        outcome, reason = "interrupted", "interrupted with Ctrl-C"
    except BaseException:
        _stop(robot)
        if log is not None:
            log.write({"type": "end", "outcome": "error", "reason": "internal error (see the traceback)", "steps": step})
        raise
    stopped = _stop(robot)
    if not stopped and outcome != "robot-fault":
        outcome, reason = "robot-fault", f"{reason}; then the robot could not be stopped (see the log)"
    if log is not None:
        extra = end_fields() if end_fields is not None else {}
        log.write({"type": "end", "outcome": outcome, "reason": reason, "steps": step, "safety": robot.counters.as_dict(), **extra})
    return SessionResult(outcome=outcome, reason=reason, steps=step, final_observation=observation)


def _stop(robot: SafetyFilter) -> bool:
    """Command zero velocity with the gripper held; False if the backend refused (it faulted)."""
    try:
        robot.command(np.zeros(TWIST_DIM), robot.last_gripper)
    except (RobotFault, OSError, RuntimeError) as error:
        logger.warning("could not command the stop: %s", error)
        return False
    return True


def _log_step(
    log: SessionLogWriter | None,
    step: int,
    observation: Observation,
    user_input: UserInput,
    command: Command | None,
    controller: Controller,
    space: Any,
    robot: SafetyFilter,
    next_observation: Observation,
    times: tuple[float, float, float, float, float],
) -> None:
    if log is None:
        return
    t_start, t_input, t_control, t_robot, t_observe = times
    log.write(
        {
            "type": "step",
            "step": step,
            "observation": observation_to_json(observation),
            "input": user_input_to_json(user_input),
            "parse": parse_to_json(getattr(controller, "last_parse", None)) if command is not None else None,
            "status": status_to_json(controller.status()),
            "control_space": control_space_to_json(space),
            "command": None if command is None else command_to_json(command.twist_base, command.gripper),
            "sent": None if command is None else command_to_json(robot.last_twist_base, robot.last_gripper),
            "next_time_s": float(next_observation.time_s),
            "timing_ms": {
                "input": 1e3 * (t_input - t_start),
                "controller": 1e3 * (t_control - t_input),
                "robot": 1e3 * (t_robot - t_control),
                "observe": 1e3 * (t_observe - t_robot),
            },
        }
    )
