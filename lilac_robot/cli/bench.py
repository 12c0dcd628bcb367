"""`lilac bench NAME`: run one benchmark and print its result as one JSON object."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil

from lilac_robot import bench as bench_package


def _benchmark_names() -> list[str]:
    path = os.path.dirname(bench_package.__file__)
    return sorted(m.name for m in pkgutil.iter_modules([path]) if not m.name.startswith("_"))


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark; prints one JSON object")
    parser.add_argument("name", choices=_benchmark_names(), help="which benchmark")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(f"lilac_robot.bench.{args.name}")
    result = module.run(args)
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0
