"""`lilac data ...`: generate demonstrations, import the public LILA dataset, inspect and plot datasets."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lilac_robot.cli._common import parse_tasks, require_positive, require_seed
from lilac_robot.errors import UserInputError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("data", help="generate, import, inspect and plot demonstration datasets")
    commands = parser.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")

    generate = commands.add_parser("generate", help="scripted-expert task demonstrations plus correction demonstrations in simulation")
    generate.add_argument("--tasks", default="all", help="'all' or comma-separated task ids (default: all)")
    generate.add_argument("--demos-per-task", type=int, default=10, help="expert demonstrations per task (default: 10)")
    generate.add_argument("--corrections-per-intent", type=int, default=None,
                          help="correction episodes per correction id (default: 2 x demos-per-task)")
    generate.add_argument("--utterances-per-episode", type=int, default=4, help="phrasings sampled per episode (default: 4)")
    generate.add_argument("--perturb", type=float, default=None,
                          help="fraction of the expert's free-space steps pushed off its path in short bursts, so the data "
                               "holds its recoveries (DART-style; 0 = none; default: data.generate.DEFAULT_PERTURB)")
    generate.add_argument("--out", type=Path, required=True, help="new dataset folder to write")
    generate.add_argument("--seed", type=int, default=0, help="master seed for scenes and sampling (default: 0)")
    generate.add_argument("--workers", type=int, default=None, help="parallel processes (default: number of CPUs)")
    generate.set_defaults(handler=_generate)

    import_lila = commands.add_parser("import-lila", help="convert the public LILA release into a dataset")
    import_lila.add_argument("lila_dir", type=Path, metavar="DIR", help="the LILA folder (holding lila-demonstrations-mturk/ and il-demonstrations-mturk/)")
    import_lila.add_argument("--out", type=Path, required=True, help="new dataset folder to write")
    import_lila.add_argument("--tasks", default="all", help="'all' or comma-separated task ids (default: all)")
    import_lila.set_defaults(handler=_import_lila)

    info = commands.add_parser("info", help="episodes per intent, steps, utterances and action statistics")
    info.add_argument("path", type=Path, help="a dataset folder (or one episode file)")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    info.set_defaults(handler=_info)

    plot = commands.add_parser("plot", help="3-D tool paths, one colour per intent, gripper closures marked")
    plot.add_argument("path", type=Path, help="a dataset folder (or one episode file)")
    plot.add_argument("--out", type=Path, required=True, help="PNG file to write")
    plot.add_argument("--intents", default=None, help="comma-separated intent ids to draw (default: all)")
    plot.set_defaults(handler=_plot)


def _require_new_output(out: Path) -> None:
    if out.exists():
        raise UserInputError(f"{out} already exists; choose a new output folder or remove it first")


def _generate(args: argparse.Namespace) -> int:
    tasks = parse_tasks(args.tasks)
    require_positive("demos-per-task", args.demos_per_task)
    require_positive("utterances-per-episode", args.utterances_per_episode)
    corrections = 2 * args.demos_per_task if args.corrections_per_intent is None else args.corrections_per_intent
    if corrections < 0:
        raise UserInputError(f"--corrections-per-intent must be zero or positive, got {corrections}")
    if args.workers is not None:
        require_positive("workers", args.workers)
    seed = require_seed(args.seed)
    if args.perturb is not None and not 0.0 <= args.perturb < 1.0:
        raise UserInputError(f"--perturb is a fraction of steps in [0, 1), got {args.perturb}; use e.g. 0.2, or 0 for none")
    _require_new_output(args.out)
    from lilac_robot.data.generate import GenerationPlan, generate_dataset

    plan = GenerationPlan(
        tasks=tasks,
        demos_per_task=args.demos_per_task,
        corrections_per_intent=corrections,
        utterances_per_episode=args.utterances_per_episode,
        seed=seed,
        **({} if args.perturb is None else {"perturb": args.perturb}),
    )
    counts = generate_dataset(plan, args.out, workers=args.workers)
    print(
        f"wrote {counts['episodes']} episodes to {args.out}: {counts['tasks']} task demonstrations "
        f"({counts['failed_tasks']} unsuccessful, kept and flagged), {counts['corrections']} corrections "
        f"({counts['corrections_skipped']} could not be placed)"
    )
    return 0


def _import_lila(args: argparse.Namespace) -> int:
    tasks = parse_tasks(args.tasks)
    _require_new_output(args.out)
    from tqdm import tqdm

    from lilac_robot.data.dataset import EpisodeWriter
    from lilac_robot.data.lila import convert_lila, read_lila
    from lilac_robot.io import atomic_directory
    from lilac_robot.world.objects import TRACKED_OBJECTS

    episodes = convert_lila(read_lila(args.lila_dir, tasks))  # validates everything before writing
    splits = {split: sum(e.metadata["split"] == split for e in episodes) for split in ("lila", "il")}
    with atomic_directory(args.out) as staging:
        extra = {"source": "lila-import", "lila_dir": str(args.lila_dir.resolve()), "splits": splits, "tasks": list(tasks)}
        with EpisodeWriter(staging, TRACKED_OBJECTS, description="the public LILA dataset, converted", manifest_extra=extra) as writer:
            for episode in tqdm(episodes, desc="writing LILA episodes", unit="episode"):
                writer.write(episode)
    print(f"wrote {len(episodes)} episodes ({splits['lila']} LILA split, {splits['il']} IL split) to {args.out}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.data.summary import format_summary, summarize

    summary = summarize(read_episodes(args.path))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from lilac_robot.cli._common import require_intent

    intents = None if args.intents is None else {require_intent(i.strip()) for i in args.intents.split(",") if i.strip()}
    if args.out.suffix.lower() != ".png":
        raise UserInputError(f"--out {args.out} must end in .png; plots are written as PNG images")
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.data.plot import plot_tcp_paths

    episodes = [e for e in read_episodes(args.path) if intents is None or e.intent in intents]
    if not episodes:
        raise UserInputError(f"{args.path} has no episodes{' of the chosen intents' if intents else ''} to plot")
    plot_tcp_paths(episodes, args.out, title=f"{args.path.name}: TCP paths of {len(episodes)} episodes (base frame)")
    print(f"wrote {args.out}")
    return 0
