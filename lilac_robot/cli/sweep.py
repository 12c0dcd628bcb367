"""`lilac sweep SPEC.toml --out DIR [--executor local|ray [--address HOST:PORT]] [--workers K]`: a resumable grid
of generate -> [aggregate] -> train -> evaluate cells (SPEC format: `sweeps/spec.py`, docs/cli.md)."""

from __future__ import annotations

import argparse

from lilac_robot.cli._common import path_argument


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sweep", help="run a grid of generate/train/evaluate cells from a TOML SPEC; resumes where it stopped")
    parser.add_argument("spec", type=path_argument, metavar="SPEC", help="the sweep SPEC (TOML; see docs/cli.md)")
    parser.add_argument("--out", type=path_argument, required=True, help="the sweep folder: new, or the same SPEC's folder to resume")
    parser.add_argument("--executor", default="local", help="where evaluation episodes run: local (process pool, default) or ray")
    parser.add_argument("--address", default=None, help="ray: the cluster's head node HOST:PORT or 'auto' (default: a private local Ray)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="episode (and generation) processes (default: up to 2 locally, one per cluster CPU on Ray)",
    )
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.cli._harness import executor_settings
    from lilac_robot.sweeps.runner import SweepRunner
    from lilac_robot.sweeps.spec import load_spec

    spec, text = load_spec(args.spec)
    executor, workers = executor_settings(args)
    document = SweepRunner(spec, text, args.out, executor=executor, workers=workers, address=args.address).run()
    print(
        f"sweep: {len(document['rows'])} grid points; table {args.out / 'sweep.md'}, {args.out / 'sweep.json'}"
        + "".join(f", plot {args.out / f'sweep_{axis}.png'}" for axis in document["swept_axes"])
    )
    return 0
