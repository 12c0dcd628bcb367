# Exercised by tests/test_teleop_cli.py
"""`lilac replay LOG`: re-run a logged session in simulation and check it reproduces every command."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("replay", help="re-run a session log in simulation; exit 1 unless every command is reproduced")
    parser.add_argument("log", type=Path, help="a session log written by lilac teleop or lilac record")
    parser.add_argument("--run", type=Path, help="use this run folder instead of the one named in the log")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.teleop.log import read_session_log
    from lilac_robot.teleop.replay import replay_session

    log = read_session_log(args.log)
    report = replay_session(log, args.run)
    if report.logged_limits_ignored:
        ignored = ", ".join(report.logged_limits_ignored)
        print(
            f"lilac replay: the log records other safety limits ({ignored}); replayed under this version's, so commands may differ",
            file=sys.stderr,
        )
    print(json.dumps({**asdict(report), "identical": report.identical, "torn_tail": log.torn_tail}, indent=2, sort_keys=True))
    return 0 if report.identical else 1
