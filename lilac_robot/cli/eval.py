# Exercised by tests/test_evaluation_runner.py, tests/test_faults_arguments.py
"""`lilac eval latent --run R --data PATH`: held-out quality of a trained run, as one JSON object.

The positional `target` chooses what to evaluate. `latent` (the model's figures: reconstruction,
controllability, consistency, scaling) is the only one for now; without a target the evaluation
harness runs (`lilac eval --runs ... --methods ...`, see `cli/_harness.py`).
"""

from __future__ import annotations

import argparse
import json

from lilac_robot.cli._common import path_argument
from lilac_robot.cli._harness import add_harness_arguments, run_harness
from lilac_robot.errors import UserInputError

TARGETS = ("latent",)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("eval", help="evaluate: 'latent' = held-out quality of a run on a dataset")
    parser.add_argument(
        "target", nargs="?", choices=TARGETS, help="latent: model quality of --run on --data (default: the evaluation harness)"
    )
    parser.add_argument("--run", type=path_argument, help="latent: run directory (lilac train --out)")
    parser.add_argument("--data", type=path_argument, help="latent: dataset folder")
    parser.add_argument(
        "--seed", type=int, default=0, help="latent: seed of the utterance draws and random directions; harness: first scene seed"
    )
    add_harness_arguments(parser)
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    if args.target == "latent":
        return _latent(args)
    return run_harness(args)


def _latent(args: argparse.Namespace) -> int:
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.models.assess import assess_run
    from lilac_robot.models.runs import load_run

    if args.run is None or args.data is None:
        raise UserInputError("lilac eval latent needs --run RUN_DIR and --data DATASET")
    run = load_run(args.run)
    episodes = read_episodes(args.data)
    print(json.dumps(assess_run(run, episodes, str(args.data), seed=args.seed), indent=2, sort_keys=True))
    return 0
