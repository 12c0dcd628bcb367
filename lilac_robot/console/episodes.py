# Exercised by tests/test_console_browser.py, tests/test_console_parts.py
"""Episodes driven from the console page: one session loop at a time, on a worker thread.

`Episodes.start(EpisodeRequest(task, method, condition, seed, ...))` builds the controller (cached
per method), the robot (a fresh simulated scene per episode, or the one real arm reset home) and
the session log, all before anything moves, so a bad request is one `UserInputError`; then the
existing `teleop.session.run_session` runs on a worker thread with the page as its input
(`console.page_input.ConsoleInput`), the `SafetyFilter` around the backend, wall-clock pacing,
and in simulation the task's own verdict as the ending. `stop()` ends it at the next step (the
proctor's stop, outcome "finished"); the page's stop button ends it as the stop button does in
`lilac teleop` (outcome "stopped"). Every episode writes a session log `lilac replay` re-runs.

Listeners (`on(event, callback)`, called on the worker thread): "episode_start" (request, log
path), "step" (StepInfo, controller), "parse" (ParseResult, request or None), "episode_end"
(`EpisodeOutcome`), "index" (IndexChange, in force). This is the API a study protocol drives.
"""

from __future__ import annotations

import functools
import itertools
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from lilac_robot.console.page_input import ConsoleInput, PageConsole, PageDevice
from lilac_robot.control.base import Controller
from lilac_robot.control.endeff import DEFAULT_ANGULAR_SPEED_RADPS, DEFAULT_LINEAR_SPEED_MPS
from lilac_robot.errors import UserInputError
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.teleop.endings import EndCheck, first_ending, task_ending, task_report, time_limit_ending
from lilac_robot.teleop.factory import build_controller, build_franka_robot, build_sim_robot, language_runtime, require_controller
from lilac_robot.teleop.live import LiveSession, SessionOptions
from lilac_robot.teleop.log import SessionLogWriter
from lilac_robot.teleop.session import StepInfo, run_session
from lilac_robot.world.layout import CONDITIONS


@dataclass(frozen=True)
class ConsoleSettings:
    """What every episode of one console shares: the run, the robot and the control rate."""

    run: Path | None
    robot: str = "sim"
    host: str | None = None
    control_rate_hz: float = 10.0
    log_dir: Path = Path("sessions")
    linear_speed_mps: float = DEFAULT_LINEAR_SPEED_MPS
    angular_speed_radps: float = DEFAULT_ANGULAR_SPEED_RADPS


@dataclass(frozen=True)
class EpisodeRequest:
    """One episode: task T, scene condition C, under method M (a controller name), from `seed`.

    `time_limit_s` ends it after that much robot time (the tasks' own 60 s also apply in
    simulation); `log_path` defaults to a new file in the console's log folder; `label` and
    `header` go into the log's header (a study's trial name, condition, participant id).
    """

    task: str
    method: str
    condition: str = "nominal"
    seed: int = 0
    time_limit_s: float | None = None
    log_path: Path | None = None
    label: str = ""
    end_on_task: bool = True
    header: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        """One `UserInputError` sentence for the first field that is not usable."""
        if self.task not in TASK_IDS:
            raise UserInputError(f"unknown task {self.task!r}; choose one of: {', '.join(TASK_IDS)}")
        require_controller(self.method)
        if self.condition not in CONDITIONS:
            raise UserInputError(f"unknown scene condition {self.condition!r}; choose one of: {', '.join(CONDITIONS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise UserInputError(f"the seed must be a non-negative integer, got {self.seed!r}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise UserInputError(f"the time limit must be positive seconds, got {self.time_limit_s!r}")


@dataclass(frozen=True)
class EpisodeOutcome:
    """How an episode ended: the session's outcome and reason, its steps and robot time (s),
    wall time (s), its log, and in simulation the task's verdict (success, failure cause)."""

    request: EpisodeRequest
    log_path: Path
    outcome: str
    reason: str
    steps: int
    duration_s: float
    wall_s: float
    success: bool | None
    failure_cause: str | None

    def to_json(self) -> dict[str, Any]:
        """JSON-ready: the request's fields inline, paths as strings."""
        request = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self.request).items()}
        return {**request, "log_path": str(self.log_path), "outcome": self.outcome, "reason": self.reason, "steps": self.steps,
                "duration_s": self.duration_s, "wall_s": self.wall_s, "success": self.success, "failure_cause": self.failure_cause}  # fmt: skip


class Episodes:
    """Starts, stops and reports the console's episodes (see the module docstring)."""

    def __init__(self, settings: ConsoleSettings, device: PageDevice, console: PageConsole) -> None:
        self.settings = settings
        self.device = device
        self.console = console
        self.limits = SafetyLimits()
        self.outcomes: list[EpisodeOutcome] = []
        self._listeners: dict[str, list[Callable[..., None]]] = defaultdict(list)
        self._controllers: dict[str, Controller] = {}
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._input: ConsoleInput | None = None
        self._request: EpisodeRequest | None = None
        self._controller: Controller | None = None
        self._log_numbers = itertools.count(1)
        self._franka: SafetyFilter | None = None
        self.world: Any = None
        """The simulated scene shown between episodes and during one (None on a real arm)."""
        if settings.robot == "franka":
            self._franka = build_franka_robot(settings.host, settings.control_rate_hz, self.limits)

    # -- listeners ------------------------------------------------------------------------------
    def on(self, event: str, callback: Callable[..., None]) -> None:
        """Call `callback` on `event` (module docstring)."""
        self._listeners[event].append(callback)

    def _emit(self, event: str, *args: Any) -> None:
        for callback in list(self._listeners[event]):
            callback(*args)

    # -- state ----------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Whether an episode's session loop is running."""
        thread = self._thread
        return thread is not None and thread.is_alive()

    @property
    def current(self) -> EpisodeRequest | None:
        """The running episode's request, else None."""
        return self._request if self.running else None

    def controller(self, method: str) -> Controller:
        """The controller for `method`, built from the run once and reused (reset per episode)."""
        require_controller(method)
        with self._lock:
            if method not in self._controllers:
                s = self.settings
                self._controllers[method] = build_controller(
                    method, s.run, limits=self.limits, linear_speed_mps=s.linear_speed_mps, angular_speed_radps=s.angular_speed_radps
                )
            return self._controllers[method]

    # -- scenes ---------------------------------------------------------------------------------
    def _robot_for(self, request: EpisodeRequest) -> tuple[SafetyFilter, Any]:
        if self._franka is not None:
            self._franka.reset(request.seed)
            return self._franka, None
        robot, backend = build_sim_robot(request.task, request.seed, self.settings.control_rate_hz, self.limits, request.condition)
        self.world = backend.world
        return robot, backend

    def show_scene(self, task: str, condition: str, seed: int) -> None:
        """Lay out (simulation) or home (a real arm) the scene of `task`/`condition`/`seed` while
        no episode runs; `UserInputError` while one does."""
        EpisodeRequest(task, "endeff", condition, seed).validate()
        if self.running:
            raise UserInputError("an episode is running; stop it before resetting the scene")
        if self._franka is not None:
            self._franka.reset(seed)
            return
        robot, backend = build_sim_robot(task, seed, self.settings.control_rate_hz, self.limits, condition)
        robot.close()
        self.world = backend.world

    def observe(self) -> Any:
        """An observation of the real arm between episodes (None in simulation)."""
        return None if self._franka is None or self.running else self._franka.observe()

    # -- episodes -------------------------------------------------------------------------------
    def default_log_path(self, request: EpisodeRequest) -> Path:
        """<log folder>/console-YYYYmmdd-HHMMSS-<n>-<task>-<method>.jsonl (a new name each time)."""
        while True:
            path = (
                self.settings.log_dir
                / f"console-{time.strftime('%Y%m%d-%H%M%S')}-{next(self._log_numbers)}-{request.task}-{request.method}.jsonl"
            )
            if not path.exists():
                return path

    def start(self, request: EpisodeRequest) -> Path:
        """Open everything for `request` and start its session loop; returns the log path."""
        request.validate()
        with self._lock:
            if self.running:
                raise UserInputError("an episode is already running; stop it first")
            controller = self.controller(request.method)
            log_path = Path(request.log_path) if request.log_path is not None else self.default_log_path(request)
            if log_path.exists():
                raise UserInputError(f"the session log {log_path} already exists; choose a new log path")
            robot, backend = self._robot_for(request)
            runtime = language_runtime(controller)
            try:
                log = SessionLogWriter(log_path, self._header(request, runtime))
            except BaseException:
                if backend is not None:
                    robot.close()
                raise
            self.device.clear()
            self.console.clear()
            source = ConsoleInput(self.device, self.console, functools.partial(self._use_index, runtime), log)
            self._input, self._request, self._controller = source, request, controller
            thread = threading.Thread(
                target=self._run, args=(request, controller, robot, backend, source, log), name="lilac-console-episode", daemon=True
            )
            self._thread = thread
            thread.start()
            return log_path

    def _header(self, request: EpisodeRequest, runtime: Any) -> dict[str, Any]:
        s = self.settings
        options = SessionOptions(
            controller=request.method, run=s.run, robot=s.robot, host=s.host, input_device="console", gamepad_config=None,
            task=request.task, seed=request.seed, control_rate_hz=s.control_rate_hz, linear_speed_mps=s.linear_speed_mps,
            angular_speed_radps=s.angular_speed_radps, log_path=Path(),
        )  # fmt: skip
        header = LiveSession(options).header(self.limits)
        header.update(condition=request.condition, label=request.label, index_version=None if runtime is None else runtime.index_version)
        return {**header, **request.header}

    def _run(
        self,
        request: EpisodeRequest,
        controller: Controller,
        robot: SafetyFilter,
        backend: Any,
        source: ConsoleInput,
        log: SessionLogWriter,
    ) -> None:
        """The worker thread: the session loop, then the outcome (an "error" outcome, then the
        exception, if the loop itself failed)."""
        started = time.perf_counter()
        verdict: dict[str, Any] = {}
        observation = None
        try:
            observation = robot.observe()
            controller.reset(observation)
            self._emit("episode_start", request, log.path)
            checks: list[EndCheck] = []
            end_fields = None
            if backend is not None:
                end_fields = functools.partial(task_report, backend)
                if request.end_on_task:
                    checks.append(task_ending(backend))
            if request.time_limit_s is not None:
                checks.append(time_limit_ending(observation.time_s, request.time_limit_s))

            def on_step(info: StepInfo) -> None:
                self._emit("step", info, controller)
                parse = getattr(controller, "last_parse", None)
                if parse is not None:
                    self._emit("parse", parse, request)

            result = run_session(
                robot, controller, source, log=log, until=first_ending(checks), on_step=on_step, pace_wall_clock=True, end_fields=end_fields
            )
            if end_fields is not None:
                verdict = end_fields()["task"]
        except BaseException as error:
            self._finish(
                EpisodeOutcome(request, log.path, "error", f"internal error: {error}", 0, 0.0, time.perf_counter() - started, None, None)
            )
            raise
        finally:
            log.close()
            source.apply_pending()  # a phrase taught in the last period is in force for the next episode
            if backend is not None:
                robot.close()
        self._finish(EpisodeOutcome(
            request, log.path, result.outcome, result.reason, result.steps, float(result.final_observation.time_s - observation.time_s),
            time.perf_counter() - started, verdict.get("success"), verdict.get("failure_cause"),
        ))  # fmt: skip

    def _finish(self, outcome: EpisodeOutcome) -> None:
        with self._lock:
            self.outcomes.append(outcome)
        self._emit("episode_end", outcome)

    def stop(self, reason: str = "the proctor stopped the episode") -> None:
        """End the running episode at its next step (nothing happens when none runs)."""
        source = self._input
        if self.running and source is not None:
            source.finish(reason)

    def wait(self, timeout_s: float | None = None) -> EpisodeOutcome | None:
        """Wait for the running episode to end; its outcome (None if it is still running)."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
            if thread.is_alive():
                return None
        return self.outcomes[-1] if self.outcomes else None

    # -- language -------------------------------------------------------------------------------
    def _use_index(self, runtime: Any, change: Any) -> None:
        runtime.use_index(change)
        self._emit("index", change)

    def runtime_for(self, method: str) -> Any:
        """The language runtime of `method`'s controller (`UserInputError` for one without language)."""
        runtime = language_runtime(self.controller(method))
        if runtime is None:
            raise UserInputError(
                f"the {method} controller understands no language, so it has nothing to teach or parse; choose lilac, lila or imitation"
            )
        return runtime

    def say(self, text: str, method: str) -> Any:
        """An utterance from the page: to the running episode's controller (parsed at its next
        step), or else parsed by `method`'s runtime at once (nothing moves); returns that parse."""
        if self.running:
            self.console.submit(text)
            return None
        parse = self.runtime_for(method).parse(text)
        self._emit("parse", parse, None)
        return parse

    def _change_index(self, method: str, make: Callable[[Any], Any]) -> Any:
        with self._lock:
            controller = self._controller if self.running and self._controller is not None else self.controller(method)
            runtime = language_runtime(controller)
            if runtime is None:
                raise UserInputError(
                    f"the {controller.name} controller understands no language, so it has nothing to teach; choose lilac, lila or imitation"
                )
            change = make(runtime)
            source = self._input
            if self.running and source is not None and controller is self._controller:
                source.queue_index_change(change)  # in force from the next step, and logged there
            else:
                self._use_index(runtime, change)
            return change

    def teach(self, utterance: str, intent: str, method: str) -> Any:
        """Teach `utterance` as `intent` (`models.runtime.IndexChange`; `TeachingRefused` says why not)."""
        return self._change_index(method, lambda runtime: runtime.teach(utterance, intent))

    def undo_teaching(self, method: str) -> Any:
        """Back to the index version before the one in force."""
        return self._change_index(method, lambda runtime: runtime.undo_teaching())

    def close(self) -> None:
        """Stop any episode, wait for it, and release the real arm."""
        self.stop("the console was closed")
        self.wait(10.0)
        if self._franka is not None:
            self._franka.close()
            self._franka = None
