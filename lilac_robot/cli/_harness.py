# Exercised by tests/test_faults_arguments.py
"""The evaluation-harness part of `lilac eval` (arguments and handler; registered by `cli/eval.py`).

    lilac eval --runs DIR... --methods lilac,lila,endeff,nolang,imitation --tasks all --episodes N
               --users oracle|population [--condition nominal|shifted|ambiguous|fixed] [--vocab FILE]
               [--workers K] [--seed S] [--executor local|ray [--address HOST:PORT]] --out DIR

Everything is validated before any episode runs or anything is written.
"""

from __future__ import annotations

import argparse
import json
import os

from lilac_robot.cli._common import parse_tasks, path_argument, require_seed
from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS, GENERALISATION_CONDITIONS
from lilac_robot.methods import METHODS


def add_harness_arguments(parser: argparse.ArgumentParser) -> None:
    """The harness options (used when `lilac eval` is given no target)."""
    group = parser.add_argument_group("evaluation harness (no target)")
    group.add_argument(
        "--runs",
        type=path_argument,
        nargs="+",
        default=[],
        metavar="DIR",
        help="run folders from lilac train (or folders holding them), one per model kind used",
    )
    group.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, from {','.join(METHODS)} (default: all)")
    group.add_argument("--tasks", default="all", help="'all' or comma-separated task ids")
    group.add_argument("--episodes", type=int, default=20, help="episodes per method, task and condition (default 20)")
    group.add_argument("--users", default="oracle", help="oracle (noise-free) or population (5 imperfect users, round-robin)")
    group.add_argument(
        "--condition",
        default="all",
        help="nominal, shifted, ambiguous, fixed (for runs trained on fixed-layout data), "
        "a comma list, or all (default: nominal, shifted and ambiguous)",
    )
    group.add_argument("--vocab", type=path_argument, help="evaluation vocabulary JSON (default: lilac_robot/users/vocabulary.json)")
    group.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel episode processes (default: up to 2, at most one per episode and CPU; on Ray one per cluster CPU)",
    )
    group.add_argument("--executor", default="local", help="local (this machine's process pool, default) or ray (a Ray cluster)")
    group.add_argument("--address", default=None, help="ray: the cluster's head node HOST:PORT or 'auto' (default: a private local Ray)")
    group.add_argument(
        "--out", type=path_argument, help="new output folder for results.json, report.md, figures, episodes.jsonl (not inside a run)"
    )


def _choices(value: str, allowed: tuple[str, ...], option: str) -> tuple[str, ...]:
    if value.strip() == "all":
        return allowed
    chosen = tuple(dict.fromkeys(v.strip() for v in value.split(",") if v.strip()))
    unknown = [v for v in chosen if v not in allowed]
    if unknown or not chosen:
        raise UserInputError(f"--{option}: unknown value {unknown[0] if unknown else value!r}; choose from {', '.join(allowed)}")
    return chosen


def build_config(args: argparse.Namespace):
    """Validate the harness arguments into an `EvaluationConfig` (raises `UserInputError`)."""
    from lilac_robot.evaluation.harness import EvaluationConfig, check_evaluation, require_episode_count, resolve_method_runs
    from lilac_robot.users.profiles import USER_GROUPS
    from lilac_robot.users.vocabulary import load_vocabulary, require_ambiguous

    if args.out is None:
        raise UserInputError("lilac eval needs --out DIR for the results (or a target such as 'latent')")
    if os.path.lexists(args.out):
        raise UserInputError(f"{args.out} already exists; choose a new --out folder or remove it first")
    methods = _choices(args.methods, METHODS, "methods")
    tasks = parse_tasks(args.tasks)
    conditions = (
        GENERALISATION_CONDITIONS if args.condition.strip() == "all" else _choices(args.condition, EVALUATION_CONDITIONS, "condition")
    )
    if args.users not in USER_GROUPS:
        raise UserInputError(f"--users must be one of {', '.join(USER_GROUPS)}, got {args.users!r}")
    require_episode_count(args.episodes)
    executor, workers = executor_settings(args)
    require_seed(args.seed)
    vocabulary = load_vocabulary(args.vocab)
    if "ambiguous" in conditions:
        require_ambiguous(vocabulary, tasks, args.vocab)
    config = EvaluationConfig(
        methods=methods,
        tasks=tasks,
        conditions=conditions,
        users=args.users,
        episodes=args.episodes,
        run_dirs=resolve_method_runs(args.runs, methods),
        vocabulary_path=args.vocab,
        workers=workers,
        seed=args.seed,
        executor=executor,
        address=args.address,
    )
    check_evaluation(config, args.out)
    return config


def executor_settings(args: argparse.Namespace) -> tuple[str, int]:
    """(executor, workers) from --executor, --workers and --address; workers 0 = every Ray CPU."""
    from lilac_robot.evaluation.executors import EXECUTORS, require_ray, require_reachable

    if args.executor not in EXECUTORS:
        raise UserInputError(f"--executor must be one of {', '.join(EXECUTORS)}, got {args.executor!r}")
    if args.address is not None and args.executor != "ray":
        raise UserInputError("--address names a Ray cluster; pass it with --executor ray")
    if args.workers is not None and args.workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {args.workers}")
    if args.executor == "ray":
        require_ray()
        if args.address not in (None, "auto"):
            require_reachable(args.address)
    if args.workers is not None:
        return args.executor, args.workers
    return args.executor, (min(2, os.cpu_count() or 1) if args.executor == "local" else 0)


def run_harness(args: argparse.Namespace) -> int:
    """`lilac eval` without a target: run the evaluation and print where the results went."""
    from lilac_robot.evaluation.harness import run_evaluation

    config = build_config(args)
    results = run_evaluation(config, args.out)
    for condition, body in results["conditions"].items():
        for method, summary in body["methods"].items():
            low, high = summary["success_ci"]
            print(
                json.dumps(
                    {
                        "condition": condition,
                        "method": method,
                        "success_rate": summary["success_rate"],
                        "success_ci": [round(low, 3), round(high, 3)],
                        "input_jerk": summary["input_jerk"],
                    }
                )
            )
    print(f"results: {args.out / 'results.json'}  report: {args.out / 'report.md'}")
    return 0
