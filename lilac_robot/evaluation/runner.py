"""Run one evaluation episode: a simulated user drives a controller through the real session loop.

    World(seed, condition) -> SimRobot(task) -> SafetyFilter      (the robot, as in `lilac teleop`)
    SimulatedUser (InputSource) -> teleop.session.run_session -> controller -> robot

The episode ends when the task's physical success check passes, when the task reports a terminal
failure, at the task's time limit (failure cause "timeout"), or when the user gives up (presses
stop: "gave-up"). The user only emits `UserInput`s;
the runner only observes (task status, TCP path, what the user said) to fill the `EpisodeRecord`.

`EpisodeRunner` keeps one controller per method (models are loaded once per process) and resets
it for every episode.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from lilac_robot.control.base import Controller
from lilac_robot.evaluation.metrics import input_jerk, path_length
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.evaluation.records import EpisodeRecord
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.factory import build_controller
from lilac_robot.teleop.endings import task_report
from lilac_robot.teleop.input import InputSource
from lilac_robot.teleop.log import SessionLogWriter
from lilac_robot.teleop.session import StepInfo, run_session
from lilac_robot.users.profiles import profile_for_episode
from lilac_robot.users.simulated import SimulatedUser
from lilac_robot.users.vocabulary import Vocabulary
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TaskStatus

DEFAULT_CONTROL_RATE_HZ = 10.0
TIMEOUT_CAUSE = "timeout"
GAVE_UP_CAUSE = "gave-up"


def _session_cause(outcome: str) -> str:
    """The failure cause of a session that ended without the task judging it."""
    return {"max-steps": TIMEOUT_CAUSE, "stopped": GAVE_UP_CAUSE}.get(outcome, outcome)


class EpisodeRunner:
    """Runs `EpisodeSpec`s; `run_dirs` maps a method needing a model to its run directory."""

    def __init__(self, run_dirs: Mapping[str, Path], vocabulary: Vocabulary, control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ):
        self.run_dirs = dict(run_dirs)
        self.vocabulary = vocabulary
        self.control_rate_hz = control_rate_hz
        self._controllers: dict[str, Controller] = {}

    def controller(self, method: str) -> Controller:
        """The method's controller, built (and its model loaded) on first use."""
        if method not in self._controllers:
            self._controllers[method] = build_controller(method, self.run_dirs.get(method))
        return self._controllers[method]

    def controller_for(self, spec: EpisodeSpec) -> Controller:
        """The controller an episode of `spec` drives (its method's)."""
        return self.controller(spec.method)

    def input_source(self, user: SimulatedUser, robot: SafetyFilter) -> InputSource:
        """What the session polls for input: the simulated user itself."""
        return user

    def run(
        self, spec: EpisodeSpec, *, on_step=None, log: SessionLogWriter | None = None, time_limit_s: float | None = None
    ) -> EpisodeRecord:
        """Run one episode; `on_step(StepInfo, user, world)` is called after every step (videos, narration).

        `log` receives every step and an end record holding the task's verdict (`lilac study`);
        `time_limit_s` ends the episode sooner than the task's own limit (cause "timeout").
        """
        world = World(spec.seed, spec.world_condition, spec.task)
        backend = SimRobot(world, control_rate_hz=self.control_rate_hz, task=spec.task)
        robot = SafetyFilter(backend)
        observation = robot.reset(spec.seed)
        controller = self.controller_for(spec)
        controller.reset(observation)
        profile = profile_for_episode(spec.users, spec.episode_index)
        user = SimulatedUser(
            spec.task, spec.method, profile, self.vocabulary, spec.user_seed, self.control_rate_hz, ambiguous=spec.condition == "ambiguous"
        )
        user.reset(observation)

        z_sent: list[np.ndarray] = []
        path = [np.asarray(observation.ee_position_base, dtype=float)]
        correcting = [False]

        def record_step(info: StepInfo) -> None:
            z_sent.append(np.asarray(info.user_input.z, dtype=float))
            path.append(np.asarray(info.next_observation.ee_position_base, dtype=float))
            correcting.append(user.correction_active)
            if on_step is not None:
                on_step(info, user, world)

        ending: list[TaskStatus] = []

        def finished(_observation) -> str | None:
            status = backend.task_status
            if status.done:
                ending.append(status)  # judged now: stopping the robot afterwards must not change it
                return "success" if status.success else status.failure_cause
            return None

        task = backend.task
        limit_s = task.time_limit_s if time_limit_s is None else min(task.time_limit_s, time_limit_s)
        max_steps = int(round(limit_s * self.control_rate_hz))
        result = run_session(robot, controller, self.input_source(user, robot), max_steps=max_steps, until=finished, on_step=record_step,
                             log=log, end_fields=lambda: task_report(backend, ending[0] if ending else None))  # fmt: skip
        status = ending[0] if ending else backend.task_status
        robot.close()
        success = bool(status.success)
        cause = None if success else (status.failure_cause or _session_cause(result.outcome))
        positions = np.asarray(path)
        return EpisodeRecord(
            method=spec.method,
            task=spec.task,
            condition=spec.condition,
            user=profile.name,
            seed=spec.seed,
            success=success,
            failure_cause=cause,
            time_s=result.steps / self.control_rate_hz,
            corrections=user.corrections,
            mode_switches=user.mode_switches,
            input_jerk=input_jerk(np.asarray(z_sent).reshape(-1, 2), self.control_rate_hz),
            path_length_m=path_length(positions),
            ee_path_base=positions,
            correction_active=np.asarray(correcting, dtype=bool),
            events=list(user.events),
        )
