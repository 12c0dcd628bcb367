"""`lilac bench NAME`: run one benchmark and print its result as one JSON object."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
from pathlib import Path

from lilac_robot import bench as bench_package


def _benchmark_names() -> list[str]:
    path = os.path.dirname(bench_package.__file__)
    return sorted(m.name for m in pkgutil.iter_modules([path]) if not m.name.startswith("_"))


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark; prints one JSON object")
    parser.add_argument("name", choices=_benchmark_names(), help="which benchmark")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    harness = parser.add_argument_group("eval, profile")
    harness.add_argument(
        "--runs",
        type=Path,
        nargs="+",
        metavar="DIR",
        help="run folders from lilac train (or a folder holding them) for lilac, lila, nolang and imitation: the acceptance mix",
    )
    harness.add_argument(
        "--episodes", type=_positive_int, help="episodes per method, task, condition and user group (default 2; 1 with --quick)"
    )
    harness.add_argument("--workers", type=_positive_int, help="worker processes (default 2)")
    harness.add_argument(
        "--baseline",
        type=Path,
        metavar="CODE_DIR",
        help="a checkout of another commit: the same grid runs with its code, alternating, and the records are compared",
    )
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(f"lilac_robot.bench.{args.name}")
    result = module.run(args)
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0
