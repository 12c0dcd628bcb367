# Exercised by tests/test_console_parts.py
"""`lilac console`: a browser page for sessions and user studies, served on this machine."""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path

from lilac_robot.cli._common import require_task
from lilac_robot.cli.teleop import validate_rate
from lilac_robot.errors import UserInputError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("console", help="serve a browser page to drive, watch, teach and proctor sessions")
    parser.add_argument(
        "--run", type=Path, help="trained run folder (lilac train --out; RUN/<model> folders offer each model); without it only endeff"
    )
    parser.add_argument(
        "--task", default="pick-banana", help="task whose scene is laid out first (default pick-banana; the page chooses per episode)"
    )
    parser.add_argument("--robot", default="sim", choices=("sim", "franka"), help="simulation or a real Franka (default sim)")
    parser.add_argument("--host", help="the Franka's IP address or hostname (with --robot franka)")
    parser.add_argument("--port", type=int, default=8080, help="port of the page on 127.0.0.1 (default 8080; the next free one if taken)")
    parser.add_argument("--rate", type=float, default=10.0, help="control rate, Hz, up to 100 (default 10)")
    parser.add_argument("--log-dir", type=Path, default=Path("sessions"), help="folder for the episodes' session logs (default sessions/)")
    parser.add_argument(
        "--light", action="store_true", help="draw the arm from its collision hulls, without shadows: for browsers without a GPU"
    )
    parser.add_argument("--max-seconds", type=float, help="stop serving after this many seconds (default: until Ctrl-C)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    require_task(args.task)
    validate_rate(args.rate)
    if args.robot == "franka" and not args.host:
        raise UserInputError("--robot franka needs --host with the robot's IP address or hostname")
    if not 0 < args.port < 65536:
        raise UserInputError(f"--port must be in 1..65535, got {args.port}")
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise UserInputError(f"--max-seconds must be positive, got {args.max_seconds:g}")
    if args.run is not None and not Path(args.run).is_dir():
        raise UserInputError(f"{args.run} is not a folder; give the --out folder of lilac train")

    from lilac_robot.console.app import ConsoleApp
    from lilac_robot.console.episodes import ConsoleSettings

    settings = ConsoleSettings(run=args.run, robot=args.robot, host=args.host, control_rate_hz=args.rate, log_dir=args.log_dir)
    app = ConsoleApp(settings, task=args.task, port=args.port, light=args.light)
    try:
        print(
            f"lilac console: open {app.url} ({', '.join(app.methods)}; logs in {args.log_dir}/); Ctrl-C ends", file=sys.stderr, flush=True
        )
        threading.Event().wait(args.max_seconds)
    finally:
        app.close()
    for number, outcome in enumerate(app.episodes.outcomes, start=1):
        print(
            f"lilac console: episode {number}: {outcome.request.task} with {outcome.request.method}: {outcome.reason}; log {outcome.log_path}",
            file=sys.stderr,
        )
    return 0
