# Exercised by tests/test_dataset_cli.py, tests/test_aggregation.py
"""`lilac data ...`: generate demonstrations, import the public LILA dataset, export to and import from
LeRobot datasets, replay, inspect and plot datasets."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from lilac_robot.cli._common import parse_tasks, path_argument, require_seed
from lilac_robot.cli._data_merge import register_merge
from lilac_robot.errors import UserInputError

PLAN_OPTIONS = ("tasks", "demos_per_task", "corrections_per_intent", "utterances_per_episode", "perturb", "seed", "condition")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("data", help="generate, import, inspect and plot demonstration datasets")
    commands = parser.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")

    generate = commands.add_parser("generate", help="scripted-expert task demonstrations plus correction demonstrations in simulation")
    generate.add_argument("--tasks", default=None, help="'all' or comma-separated task ids (default: all)")
    generate.add_argument("--demos-per-task", type=int, default=None, help="expert demonstrations per task (default: 10)")
    generate.add_argument(
        "--corrections-per-intent", type=int, default=None, help="correction episodes per correction id (default: 2 x demos-per-task)"
    )
    generate.add_argument("--utterances-per-episode", type=int, default=None, help="phrasings sampled per episode (default: 4)")
    generate.add_argument(
        "--perturb",
        type=float,
        default=None,
        help="fraction of the expert's free-space steps pushed off its path in short bursts, so the data "
        "holds its recoveries (DART-style; 0 = none; default: data.generation_plan.DEFAULT_PERTURB)",
    )
    generate.add_argument(
        "--out", type=path_argument, required=True, help="new dataset folder to write (with --resume: the one to complete)"
    )
    generate.add_argument("--seed", type=int, default=None, help="master seed for scenes and sampling (default: 0)")
    generate.add_argument(
        "--condition",
        default=None,
        help="scene layouts: nominal (random within the documented ranges; default), "
        "fixed (one arrangement put back roughly, as in the LILA and LILAC studies), shifted, "
        "or lila (the twin of the LILA workspace)",
    )
    generate.add_argument(
        "--workers", type=int, default=None, help="parallel processes (default: number of CPUs; at most one per job and CPU)"
    )
    generate.add_argument("--resume", action="store_true", help="complete the interrupted dataset at --out with the plan stored in it")
    generate.set_defaults(handler=_generate)

    import_lila = commands.add_parser("import-lila", help="convert the public LILA release into a dataset")
    import_lila.add_argument(
        "lila_dir",
        type=path_argument,
        metavar="DIR",
        help="the LILA folder (holding lila-demonstrations-mturk/ and il-demonstrations-mturk/)",
    )
    import_lila.add_argument("--out", type=path_argument, required=True, help="new dataset folder to write")
    import_lila.add_argument("--tasks", default="all", help="'all' or comma-separated task ids (default: all)")
    import_lila.add_argument(
        "--splits",
        default="lila,il",
        help="comma-separated splits: lila (15 demonstrations per task, what LILA's "
        "models were trained on), il (30 per task) (default: both)",
    )
    import_lila.set_defaults(handler=_import_lila)

    export = commands.add_parser("export", help="write a dataset in another format (LeRobotDataset v3.0)")
    export.add_argument("path", type=path_argument, metavar="DATASET", help="a lilac dataset folder")
    export.add_argument("--format", required=True, choices=("lerobot",), help="lerobot: LeRobotDataset v3.0")
    export.add_argument("--out", type=path_argument, required=True, help="new folder to write (not inside DATASET)")
    export.add_argument("--video", action="store_true", help="also render each simulated episode to videos/observation.images.<camera>/")
    export.add_argument("--cameras", default="front", help="with --video: comma-separated cameras from user, front, top (default: front)")
    export.add_argument(
        "--dtype",
        default="float32",
        choices=("float32", "float64"),
        help="float32 (what LeRobot policies read; default) or float64 (every number kept exactly)",
    )
    export.set_defaults(handler=_export)

    import_lerobot = commands.add_parser("import-lerobot", help="convert a LeRobotDataset v3.0 of a Franka into a dataset")
    import_lerobot.add_argument(
        "lerobot_dir", type=path_argument, metavar="DIR", help="the LeRobot dataset folder (holding meta/info.json)"
    )
    import_lerobot.add_argument("--out", type=path_argument, required=True, help="new dataset folder to write")
    import_lerobot.add_argument("--intent", default=None, help="the intent id of every episode (when the task strings are not intent ids)")
    import_lerobot.add_argument("--intent-map", type=path_argument, default=None, help="JSON file {task string: intent id}")
    import_lerobot.add_argument(
        "--joint-columns",
        default=None,
        help="START:STOP of the 7 joint positions in observation.state (default: the columns named joint_1..joint_7)",
    )
    import_lerobot.set_defaults(handler=_import_lerobot)

    aggregate = commands.add_parser(
        "aggregate",
        help="roll simulated users out on a model, label the states they visit with the "
        "expert, add them and retrain, round after round (DAgger)",
    )
    aggregate.add_argument("--data", type=path_argument, required=True, help="the dataset the run was trained on")
    aggregate.add_argument(
        "--run", type=path_argument, required=True, help="a LILA, LILAC or no-language run (lilac train --out) to roll out"
    )
    aggregate.add_argument(
        "--out", type=path_argument, required=True, help="new dataset folder: the input episodes plus every round's rollouts"
    )
    aggregate.add_argument("--rounds", type=int, default=3, help="rounds of rollouts (default: 3)")
    aggregate.add_argument("--rollouts", type=int, default=10, help="rollouts per task and round (default: 10)")
    aggregate.add_argument(
        "--users", default="oracle,population", help="user groups the rollouts cycle through (default: oracle,population)"
    )
    aggregate.add_argument("--tasks", default="all", help="'all' or comma-separated task ids (default: all)")
    aggregate.add_argument(
        "--condition",
        default="nominal",
        help="scene condition of the rollouts: nominal (default), fixed or shifted; the one the dataset was generated in",
    )
    aggregate.add_argument("--seed", type=int, default=0, help="seed of the rollouts' scenes and users (default: 0)")
    aggregate.add_argument("--workers", type=int, default=None, help="parallel rollout processes (default: number of CPUs)")
    aggregate.add_argument("--json", action="store_true", help="print the round reports as one JSON object")
    aggregate.set_defaults(handler=_aggregate)

    replay = commands.add_parser(
        "replay",
        help="replay each task episode's joint trajectory in simulation, in its own recorded scene "
        "(LILA imports: in the lila twin), and report the task success per task",
    )
    replay.add_argument("path", type=path_argument, metavar="DATASET", help="a dataset folder")
    replay.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    replay.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    replay.set_defaults(handler=_replay)

    twin = commands.add_parser(
        "twin",
        help="the LILA twin's placements from a LILA import, and the twin estimation's error on generated data (whose layouts are known)",
    )
    twin.add_argument("path", type=path_argument, metavar="DATASET", help="a dataset folder")
    twin.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    twin.set_defaults(handler=_twin)

    register_merge(commands)

    info = commands.add_parser("info", help="episodes per intent, steps, utterances and action statistics")
    info.add_argument("path", type=path_argument, help="a dataset folder (or one episode file)")
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    info.set_defaults(handler=_info)

    plot = commands.add_parser("plot", help="3-D tool paths, one colour per intent, gripper closures marked")
    plot.add_argument("path", type=path_argument, help="a dataset folder (or one episode file)")
    plot.add_argument("--out", type=path_argument, required=True, help="PNG file to write")
    plot.add_argument("--intents", default=None, help="comma-separated intent ids to draw (default: all)")
    plot.set_defaults(handler=_plot)


def _aggregate(args: argparse.Namespace) -> int:
    from lilac_robot.aggregation.rounds import AggregationPlan, aggregate_dataset

    if args.workers is not None and args.workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {args.workers}")
    plan = AggregationPlan(
        rounds=args.rounds,
        rollouts_per_task=args.rollouts,
        users=tuple(u.strip() for u in args.users.split(",") if u.strip()),
        tasks=parse_tasks(args.tasks),
        condition=args.condition,
        seed=require_seed(args.seed),
    )
    summary = aggregate_dataset(args.data, args.run, plan, args.out, workers=args.workers, progress=not args.json)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return 0
    for report in summary["rounds"]:
        print(
            f"round {report['round']}: {report['rollouts']} rollouts, unaided success {report['unaided_success_rate']:.0%}, "
            f"with takeovers {report['assisted_success_rate']:.0%}, {report['takeovers_per_rollout']:.1f} takeovers per rollout, "
            f"{report['relabelled_steps']} steps relabelled ({report['rollout_s']:.0f} s rolling out, {report['train_s']:.0f} s training)"
        )
    print(f"wrote {args.out}: {summary['episodes']} episodes ({summary['aggregated']} aggregated)")
    return 0


def _generate(args: argparse.Namespace) -> int:
    from lilac_robot.data.generate import generate_dataset, resume_dataset
    from lilac_robot.data.generation_plan import DEFAULT_PERTURB, GenerationPlan

    if args.workers is not None and args.workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {args.workers}")
    try:
        if args.resume:
            given = [f"--{name.replace('_', '-')}" for name in PLAN_OPTIONS if getattr(args, name) is not None]
            if given:
                raise UserInputError(f"--resume continues the plan stored in {args.out}; drop {', '.join(given)}")
            counts = resume_dataset(args.out, workers=args.workers)
            if counts["already_complete"]:
                print(f"{args.out} is already complete; nothing to do")
                return 0
        else:
            demos = 10 if args.demos_per_task is None else args.demos_per_task
            plan = GenerationPlan(
                tasks=parse_tasks("all" if args.tasks is None else args.tasks),
                demos_per_task=demos,
                corrections_per_intent=2 * demos if args.corrections_per_intent is None else args.corrections_per_intent,
                utterances_per_episode=4 if args.utterances_per_episode is None else args.utterances_per_episode,
                seed=require_seed(0 if args.seed is None else args.seed),
                perturb=DEFAULT_PERTURB if args.perturb is None else args.perturb,
                condition="nominal" if args.condition is None else args.condition,
            )
            counts = generate_dataset(plan, args.out, workers=args.workers)
    except KeyboardInterrupt:
        if args.out.is_dir():
            print(
                f"lilac: the dataset {args.out} is incomplete; finish it with: lilac data generate --resume --out {args.out}",
                file=sys.stderr,
            )
        raise
    print(
        f"wrote {counts['episodes']} episodes to {args.out}: {counts['tasks']} task demonstrations "
        f"({counts['failed_tasks']} unsuccessful, kept and flagged), {counts['corrections']} corrections "
        f"({counts['corrections_skipped']} could not be placed)"
    )
    return 0


def _import_lila(args: argparse.Namespace) -> int:
    tasks = parse_tasks(args.tasks)
    from tqdm import tqdm

    from lilac_robot.data.dataset import DATASET_KIND, EpisodeWriter
    from lilac_robot.data.lila import convert_lila, read_lila
    from lilac_robot.folders import atomic_directory, check_output_folder
    from lilac_robot.world.objects import TRACKED_OBJECTS

    check_output_folder(args.out, DATASET_KIND, inputs=[args.lila_dir])  # before any reading, so a bad --out costs nothing
    episodes = convert_lila(
        read_lila(args.lila_dir, tasks, tuple(s.strip() for s in args.splits.split(",") if s.strip()))
    )  # validates all before writing
    splits = {split: sum(e.metadata["split"] == split for e in episodes) for split in ("lila", "il")}
    with atomic_directory(args.out, DATASET_KIND, inputs=[args.lila_dir]) as staging:
        extra: dict[str, Any] = {"source": "lila-import", "lila_dir": str(args.lila_dir.resolve()), "splits": splits, "tasks": list(tasks)}
        with EpisodeWriter(staging, TRACKED_OBJECTS, description="the public LILA dataset, converted", manifest_extra=extra) as writer:
            for episode in tqdm(episodes, desc="writing LILA episodes", unit="episode"):
                writer.write(episode)
    print(f"wrote {len(episodes)} episodes ({splits['lila']} LILA split, {splits['il']} IL split) to {args.out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from lilac_robot.data.lerobot_export import export_lerobot

    cameras = tuple(c.strip() for c in args.cameras.split(",") if c.strip()) if args.video else ()
    if args.video and not cameras:
        raise UserInputError("--cameras is empty; name at least one of user, front, top")
    summary = export_lerobot(args.path, args.out, dtype=args.dtype, cameras=cameras)
    videos = f", videos from {', '.join(summary.videos)}" if summary.videos else ""
    print(
        f"wrote a LeRobotDataset v3.0 to {args.out}: {summary.episodes} episodes, {summary.frames} frames, {summary.tasks} tasks, "
        f"{summary.language_events} language events{videos}"
    )
    return 0


def _import_lerobot(args: argparse.Namespace) -> int:
    from lilac_robot.cli._common import require_intent
    from lilac_robot.data.dataset import DATASET_KIND, EpisodeWriter
    from lilac_robot.data.lerobot_import import ImportOptions, parse_joint_columns, read_lerobot
    from lilac_robot.folders import atomic_directory, check_output_folder
    from lilac_robot.world.objects import TRACKED_OBJECTS

    check_output_folder(args.out, DATASET_KIND, inputs=[args.lerobot_dir])  # before any reading

    intent_map = None
    if args.intent_map is not None:
        try:
            intent_map = json.loads(args.intent_map.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise UserInputError(f"--intent-map {args.intent_map} is not a readable JSON file of {{task string: intent id}}") from None
        if not isinstance(intent_map, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in intent_map.items()):
            raise UserInputError(f"--intent-map {args.intent_map} must be one JSON object of {{task string: intent id}}")
    options = ImportOptions(
        intent=None if args.intent is None else require_intent(args.intent),
        intent_map=intent_map,
        joint_columns=None if args.joint_columns is None else parse_joint_columns(args.joint_columns),
    )
    episodes, exported_from = read_lerobot(args.lerobot_dir, options)  # validates everything before writing
    extra: dict[str, Any] = {"source": "lerobot-import", "lerobot_dir": str(args.lerobot_dir.resolve())}
    if exported_from:
        extra["exported_from"] = {k: v for k, v in exported_from.items() if k not in ("object_names", "format", "schema_version")}
    with atomic_directory(args.out, DATASET_KIND, inputs=[args.lerobot_dir]) as staging:
        with EpisodeWriter(staging, TRACKED_OBJECTS, description="a LeRobot dataset, converted", manifest_extra=extra) as writer:
            for episode in episodes:
                writer.write(episode)
    print(f"wrote {len(episodes)} episodes ({sum(e.num_steps for e in episodes)} steps) to {args.out}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from lilac_robot.data.dataset import read_manifest
    from lilac_robot.data.replay import replay_dataset, summarize

    if args.workers < 1:
        raise UserInputError(f"--workers must be at least 1, got {args.workers}")
    read_manifest(args.path)  # a clear error for a folder that is no dataset, before any work
    summary = summarize(list(replay_dataset(args.path, workers=args.workers)))
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return 0
    for task, row in summary["tasks"].items():
        causes = ", ".join(f"{cause} {count}" for cause, count in row["failure_causes"].items()) or "none"
        print(f"{task}: {row['success_rate']:.0%} of {row['episodes']} episodes (failures: {causes})")
    print(f"all: {summary['success_rate']:.0%} of {summary['episodes']} episodes")
    return 0


def _twin(args: argparse.Namespace) -> int:
    from lilac_robot.data.dataset import read_episodes, read_manifest
    from lilac_robot.data.lila_twin import estimate_errors, twin_distribution

    manifest = read_manifest(args.path)
    episodes = read_episodes(args.path)
    imported = [e for e in episodes if e.source == "lila-import"]
    seeded = [e for e in episodes if e.seed is not None and e.source == "expert"]
    if not imported and not seeded:
        raise UserInputError(
            f"{args.path} holds neither LILA imports nor generated demonstrations; give a dataset of lilac data import-lila or generate"
        )
    plan = manifest.get("plan")
    condition = str(plan.get("condition", "nominal")) if isinstance(plan, dict) else "nominal"
    twin = twin_distribution(imported) if imported else None
    errors = estimate_errors(seeded, condition) if seeded else None
    if args.json:
        print(json.dumps({"twin": twin, "estimate_errors": errors}, sort_keys=True))
        return 0
    for task, placements in (twin or {}).items():
        for name, ((x, y, z, yaw), (sx, sy, syaw)) in placements.items():
            print(f"twin {task} {name}: ({x:.3f}, {y:.3f}) m +- ({sx:.3f}, {sy:.3f}), {z:.3f} m up, yaw {yaw:.1f} +- {syaw:.1f} deg")
    for task, objects in (errors or {}).items():
        for name, row in objects.items():
            print(
                f"error {task} {name}: {100 * row['horizontal_median_m']:.1f} cm across, {100 * row['height_median_m']:.1f} cm in height "
                f"(median of {row['demonstrations']})"
            )
    return 0


def _info(args: argparse.Namespace) -> int:
    from lilac_robot.data.dataset import is_complete, read_episodes, read_manifest
    from lilac_robot.data.summary import format_summary, summarize

    summary = summarize(read_episodes(args.path))
    summary["complete"] = True if args.path.is_file() else is_complete(read_manifest(args.path))
    print(json.dumps(summary, indent=2, allow_nan=False) if args.json else format_summary(summary))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from lilac_robot.cli._common import require_intent

    intents = None if args.intents is None else {require_intent(i.strip()) for i in args.intents.split(",") if i.strip()}
    if args.out.suffix.lower() != ".png":
        raise UserInputError(f"--out {args.out} must end in .png; plots are written as PNG images")
    from lilac_robot.io import require_file_output

    require_file_output(args.out)
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.data.plot import plot_tcp_paths

    episodes = [e for e in read_episodes(args.path) if intents is None or e.intent in intents]
    if not episodes:
        raise UserInputError(f"{args.path} has no episodes{' of the chosen intents' if intents else ''} to plot")
    plot_tcp_paths(episodes, args.out, title=f"{args.path.name}: TCP paths of {len(episodes)} episodes (base frame)")
    print(f"wrote {args.out}")
    return 0
