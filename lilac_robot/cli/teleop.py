# Exercised by tests/test_teleop_cli.py, tests/test_teleop_takeover.py
"""`lilac teleop`: drive the (simulated or real) arm with a joystick and language."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from lilac_robot.cli._common import path_argument, require_seed, require_task
from lilac_robot.errors import UserInputError
from lilac_robot.methods import LATENT_METHODS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("teleop", help="teleoperate with a joystick and language (LILAC and baselines)")
    parser.add_argument("--run", type=Path, help="trained run folder (from lilac train); not needed for --controller endeff")
    parser.add_argument("--controller", default="lilac", help="lilac | lila | nolang | endeff | imitation (default lilac)")
    parser.add_argument("--robot", default="sim", choices=("sim", "franka"), help="simulation or a real Franka (default sim)")
    parser.add_argument("--host", help="the Franka's IP address or hostname (with --robot franka)")
    parser.add_argument("--input", default="gamepad", help="gamepad | keyboard | spacemouse (default gamepad)")
    parser.add_argument("--gamepad-config", type=Path, help="JSON file mapping gamepad axes and buttons (see docs/cli.md)")
    parser.add_argument("--task", default="pick-banana", help="task whose scene to load in simulation (default pick-banana)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed in simulation (default 0)")
    parser.add_argument("--rate", type=float, default=10.0, help="control rate, Hz, up to 100 (default 10)")
    parser.add_argument("--linear-speed", type=float, default=0.10, help="end-effector control: full-stick speed, m/s (default 0.10)")
    parser.add_argument("--angular-speed", type=float, default=0.50, help="end-effector control: full-stick rate, rad/s (default 0.50)")
    parser.add_argument("--log", type=Path, help="session log to write (default sessions/teleop-<time>.jsonl)")
    parser.add_argument("--video", type=Path, help="also save the scene with the control-space overlay as an .mp4 (simulation)")
    parser.add_argument("--max-seconds", type=float, help="end the session after this many seconds")
    parser.add_argument("--headless", action="store_true", help="no viewer window, even when a display exists")
    parser.add_argument(
        "--speech-model",
        type=Path,
        help="local faster-whisper model folder: speak utterances (push-to-talk on the correction button); needs lilac-robot[speech]",
    )
    parser.add_argument("--keep-going", action="store_true", help="in simulation, do not end the session when the task succeeds or fails")
    parser.add_argument(
        "--takeover",
        action="store_true",
        help="the takeover button hands the arm to end-effector control and back (HG-DAgger); lilac, lila and nolang only",
    )
    parser.add_argument(
        "--record-takeovers",
        type=path_argument,
        metavar="DATASET",
        help="with --takeover in simulation: append the session to this dataset, labelled by the steps you drove",
    )
    parser.set_defaults(handler=_run)


def validate_rate(rate_hz: float) -> float:
    """A control rate in (0, 100] Hz."""
    from lilac_robot.teleop.session import MAX_RATE_HZ

    if not 0 < rate_hz <= MAX_RATE_HZ:
        raise UserInputError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz:g}")
    return rate_hz


def default_log_path(prefix: str) -> Path:
    """sessions/<prefix>-YYYYmmdd-HHMMSS.jsonl under the current folder."""
    return Path("sessions") / f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.teleop.factory import INPUT_DEVICES, require_controller

    controller_name = require_controller(args.controller)
    if args.input not in INPUT_DEVICES:
        raise UserInputError(f"unknown input device {args.input!r}; choose one of: {', '.join(INPUT_DEVICES)}")
    require_task(args.task)
    require_seed(args.seed)
    validate_rate(args.rate)
    if args.robot == "franka" and not args.host:
        raise UserInputError("--robot franka needs --host with the robot's IP address or hostname")
    if args.video is not None and args.robot != "sim":
        raise UserInputError("--video renders the simulated scene; drop it with --robot franka")
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise UserInputError(f"--max-seconds must be positive, got {args.max_seconds:g}")
    if args.speech_model is not None:
        from lilac_robot.teleop.speech import check_speech_model_folder

        check_speech_model_folder(args.speech_model)
    if args.takeover and controller_name not in LATENT_METHODS:
        raise UserInputError(
            f"--takeover hands a learned control space's arm to end-effector control; use it with --controller lilac, lila or nolang, not {controller_name}"
        )
    if args.record_takeovers is not None and not args.takeover:
        raise UserInputError("--record-takeovers records what you drove after pressing takeover; add --takeover")
    if args.record_takeovers is not None and args.robot != "sim":
        raise UserInputError("--record-takeovers needs --robot sim: a real robot's observations carry no object positions for the dataset")
    if args.record_takeovers is not None:
        from lilac_robot.data.dataset import check_appendable

        from lilac_robot.world.objects import TRACKED_OBJECTS

        check_appendable(args.record_takeovers, TRACKED_OBJECTS)
    log_path = args.log if args.log is not None else default_log_path("teleop")
    if log_path.exists():
        raise UserInputError(f"the session log {log_path} already exists; choose a new --log path")

    from lilac_robot.teleop.live import LiveSession, SessionOptions
    from lilac_robot.teleop.recording import EpisodeRecorder

    options = SessionOptions(
        controller=controller_name,
        run=args.run,
        robot=args.robot,
        host=args.host,
        input_device=args.input,
        gamepad_config=args.gamepad_config,
        task=args.task,
        seed=args.seed,
        control_rate_hz=args.rate,
        linear_speed_mps=args.linear_speed,
        angular_speed_radps=args.angular_speed,
        log_path=log_path,
        video_path=args.video,
        max_seconds=args.max_seconds,
        headless=args.headless,
        end_on_task=not args.keep_going,
        speech_model=args.speech_model,
        takeover=args.takeover,
    )
    recorder = EpisodeRecorder()
    session = LiveSession(options, on_step=recorder.record)
    result = session.run()
    print(f"lilac teleop: {result.reason} ({result.steps} steps); log: {log_path}", file=sys.stderr)
    if args.record_takeovers is not None:
        _save_takeovers(args.record_takeovers, recorder, session, options, log_path)
    return {"robot-fault": 1, "device-lost": 1, "interrupted": 130}.get(result.outcome, 0)


def _save_takeovers(dataset: Path, recorder, session, options, log_path: Path) -> None:
    """Append the session, labelled by its takeovers, to `dataset` (nothing if there was none)."""
    from lilac_robot.data.dataset import EpisodeWriter
    from lilac_robot.world.objects import TRACKED_OBJECTS

    instruction = session.last_instruction or options.task
    metadata = {"session_log": str(log_path), **session.task_verdict}
    episode = recorder.takeover_episode(instruction, options.task, options.control_rate_hz, options.seed, metadata)
    if episode is None:
        print("lilac teleop: you did not take over, so nothing was recorded", file=sys.stderr)
        return
    with EpisodeWriter(dataset, TRACKED_OBJECTS, description="takeover recordings (HG-DAgger)") as writer:
        path = writer.write(episode)
    print(f"lilac teleop: saved {path} ({int(episode.intervened.sum())} of {episode.num_steps} steps driven by you)", file=sys.stderr)
