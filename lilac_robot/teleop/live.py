# Exercised by tests/test_session.py, tests/test_session_lilac.py
"""A person's session, assembled: controller, device + console, robot, log, viewer and video.

Everything that can fail on bad input (unknown controller, run without that model, missing
device, unreachable robot, existing log) is opened before the robot receives its first command,
so such failures are one `UserInputError` sentence with nothing moved. Resources are released in
reverse order however the session ends; a video is written to a temporary file and renamed into
place on close, so it is either complete or absent.
"""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lilac_robot import __version__
from lilac_robot.control.base import ControllerStatus
from lilac_robot.control.takeover import TakeoverController
from lilac_robot.io import atomic_path
from lilac_robot.methods import LANGUAGE_METHODS
from lilac_robot.robot.base import Observation
from lilac_robot.teleop.console import TerminalConsole
from lilac_robot.teleop.endings import EndCheck, first_ending, task_ending, task_report, time_limit_ending
from lilac_robot.teleop.factory import build_controller, build_device, build_franka_robot, build_sim_robot
from lilac_robot.teleop.human import Console, HumanInput, MergedConsole
from lilac_robot.teleop.log import SessionLogWriter
from lilac_robot.teleop.session import SessionResult, StepInfo, run_session


@dataclass(frozen=True)
class SessionOptions:
    """What `lilac teleop` (and `lilac record`) asked for; see `lilac teleop --help`."""

    controller: str
    run: Path | None
    robot: str
    host: str | None
    input_device: str
    gamepad_config: Path | None
    task: str
    seed: int
    control_rate_hz: float
    linear_speed_mps: float
    angular_speed_radps: float
    log_path: Path
    video_path: Path | None = None
    max_seconds: float | None = None
    headless: bool = False
    language_console: bool = True
    end_on_task: bool = True
    """In simulation, end the session (outcome `done`) once the task succeeds or fails."""
    speech_model: Path | None = None
    """A local faster-whisper model folder: utterances may also be spoken (push-to-talk)."""
    takeover: bool = False
    """The takeover button hands the arm to end-effector control and back (HG-DAgger, `control.takeover`)."""


class LiveSession:
    """Runs one session for a person (see the module docstring)."""

    def __init__(self, options: SessionOptions, *, on_step: Callable[[StepInfo], None] | None = None) -> None:
        self.options = options
        self.extra_on_step = on_step
        self._last_status: ControllerStatus | None = None
        self.task_verdict: dict[str, Any] = {}
        """After `run` in simulation with a task: {"success": bool, "failure_cause": str | None}."""
        self.last_instruction: str | None = None
        """After `run`: the instruction that was in force when the session ended, if any."""

    def header(self, limits: Any) -> dict[str, Any]:
        """The log header: everything `lilac replay` needs to rebuild the session."""
        o = self.options
        return {
            "lilac_version": __version__,
            "controller": o.controller,
            "run": str(o.run.resolve()) if o.run is not None else None,
            "robot": o.robot,
            "host": o.host,
            "input": o.input_device,
            "task": o.task,
            "seed": o.seed,
            "control_rate_hz": o.control_rate_hz,
            "linear_speed_mps": o.linear_speed_mps,
            "angular_speed_radps": o.angular_speed_radps,
            "takeover": o.takeover,
            "safety_limits": asdict(limits),
        }

    def run(self) -> SessionResult:
        """Open everything, run the loop, close everything; returns how the session ended."""
        from lilac_robot.robot.safety_limits import SafetyLimits

        o = self.options
        limits = SafetyLimits()
        with contextlib.ExitStack() as stack:
            controller = build_controller(
                o.controller, o.run, limits=limits, linear_speed_mps=o.linear_speed_mps, angular_speed_radps=o.angular_speed_radps
            )
            if o.takeover:
                takeover = build_controller(
                    "endeff", None, limits=limits, linear_speed_mps=o.linear_speed_mps, angular_speed_radps=o.angular_speed_radps
                )
                controller = TakeoverController(controller, takeover)
            device = build_device(o.input_device, o.gamepad_config)
            stack.callback(device.close)
            console = self._open_console(stack)
            world, backend = None, None
            if o.robot == "sim":
                robot, backend = build_sim_robot(o.task, o.seed, o.control_rate_hz, limits)
                world = backend.world
            else:
                robot = build_franka_robot(o.host, o.control_rate_hz, limits)
            stack.callback(robot.close)
            log = SessionLogWriter(o.log_path, self.header(limits))
            stack.callback(log.close)
            displays = self._open_displays(stack, world, controller)
            observation = robot.observe()
            controller.reset(observation)
            print(self._greeting(), file=sys.stderr)

            def on_step(info: StepInfo) -> None:
                space = controller.control_space(info.next_observation)
                status = controller.status()
                self.last_instruction = status.instruction or self.last_instruction
                for display in displays:
                    display(info.next_observation, space, status)
                self._print_status_changes(status)
                if self.extra_on_step is not None:
                    self.extra_on_step(info)

            checks: list[EndCheck] = []
            end_fields = None
            if backend is not None and backend.task is not None:
                end_fields = functools.partial(task_report, backend)
                if o.end_on_task:
                    checks.append(task_ending(backend))
            if o.max_seconds is not None:
                checks.append(time_limit_ending(observation.time_s, o.max_seconds))
            result = run_session(
                robot, controller, HumanInput(device, console), log=log, on_step=on_step, until=first_ending(checks),
                pace_wall_clock=True, end_fields=end_fields,
            )  # fmt: skip
            if end_fields is not None:
                verdict = end_fields()["task"]
                self.task_verdict = {"success": verdict["success"], "failure_cause": verdict["failure_cause"]}
            return result

    def _open_console(self, stack: contextlib.ExitStack) -> Console | None:
        """The terminal console, merged with push-to-talk speech when a speech model is given."""
        o = self.options
        if not o.language_console:
            return None
        if o.speech_model is None:
            console: Console = TerminalConsole()
            stack.callback(console.close)
            return console
        from lilac_robot.teleop.speech import Microphone, SpeechConsole, load_whisper

        speech = SpeechConsole(load_whisper(o.speech_model))
        console = MergedConsole(speech, TerminalConsole())
        stack.callback(console.close)
        stack.callback(Microphone(speech.feed).close)
        return console

    def _open_displays(self, stack: contextlib.ExitStack, world: Any, controller: Any) -> list[Callable[..., None]]:
        from lilac_robot.teleop.viewer import display_available

        displays: list[Callable[..., None]] = []
        if world is None:
            return displays
        if not self.options.headless and display_available():
            from lilac_robot.teleop.viewer import SessionViewer

            viewer = SessionViewer(world.model, world.data)
            stack.callback(viewer.close)
            displays.append(lambda obs, space, status: viewer.update(obs.ee_position_base, space, status))
        if self.options.video_path is not None:
            displays.append(open_video(stack, self.options.video_path, world, self.options.control_rate_hz))
        return displays

    def _greeting(self) -> str:
        o = self.options
        say = "press the correction button and speak, or type" if o.speech_model is not None else "type"
        first = f"{say} an instruction and press Enter" if o.controller in LANGUAGE_METHODS else "move the stick"
        takeover = "; the takeover button hands the arm to end-effector control and back" if o.takeover else ""
        return f"lilac teleop: {o.controller} on {o.robot} ({o.task}, seed {o.seed}) at {o.control_rate_hz:g} Hz; {first}{takeover}; stop button or Ctrl-C ends"

    def _print_status_changes(self, status: ControllerStatus) -> None:
        if status != self._last_status:
            parts = [f"{k}={v}" for k, v in asdict(status).items() if v is not None and k != "controller"]
            print("lilac teleop: " + ", ".join(parts), file=sys.stderr)
            self._last_status = status


def open_video(stack: contextlib.ExitStack, path: Path, world: Any, fps: float) -> Callable[..., None]:
    """A display that appends overlay frames to an .mp4 written atomically when `stack` closes."""
    import imageio_ffmpeg

    from lilac_robot.teleop.display import OverlayRenderer

    renderer = OverlayRenderer(world.model, world.data)
    stack.callback(renderer.close)
    tmp_path = stack.enter_context(atomic_path(Path(path)))
    # The temporary name has no .mp4 suffix, so the container is named explicitly.
    writer = imageio_ffmpeg.write_frames(str(tmp_path), (renderer.width, renderer.height), fps=fps, output_params=["-f", "mp4"])
    writer.send(None)  # start ffmpeg
    stack.callback(writer.close)

    def add_frame(obs: Observation, space: Any, status: ControllerStatus) -> None:
        writer.send(np.ascontiguousarray(renderer.render(np.asarray(obs.ee_position_base), space, status)))

    return add_frame
