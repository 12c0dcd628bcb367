# Exercised by tests/test_world_cli.py
"""`lilac world render|expert`: look at the simulated scene, and measure the scripted expert."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lilac_robot.cli._common import parse_tasks, path_argument, require_positive, require_seed, require_task
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory
from lilac_robot.io import require_file_output

VIDEO_KIND = "expert videos"

CAMERA_CHOICES = ("user", "front", "top")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("world", help="render the simulated scene or run the scripted expert")
    commands = parser.add_subparsers(dest="world_command", required=True, metavar="SUBCOMMAND")

    render = commands.add_parser("render", help="write a PNG of the scene a task and seed determine")
    render.add_argument("--task", required=True, help="task id (the scene holds every object; the id is validated)")
    render.add_argument("--seed", type=int, default=0, help="scene seed (non-negative)")
    render.add_argument(
        "--condition",
        default="nominal",
        help="scene layouts: nominal, shifted, fixed or lila (the twin of the LILA workspace; default nominal)",
    )
    render.add_argument("--camera", choices=CAMERA_CHOICES, default="user")
    render.add_argument("--out", type=path_argument, required=True, help="output PNG path")
    render.set_defaults(handler=_render)

    expert = commands.add_parser("expert", help="run the scripted expert; prints one JSON line per task")
    expert.add_argument("--task", default="all", help="'all' or comma-separated task ids")
    expert.add_argument("--seeds", type=int, default=50, help="seeds 0..N-1 per task")
    expert.add_argument(
        "--condition",
        default="nominal",
        help="scene layouts: nominal, shifted, fixed or lila (the twin of the LILA workspace; default nominal)",
    )
    expert.add_argument("--rate", type=float, default=10.0, help="control rate, Hz (divides 500, at most 100)")
    expert.add_argument("--video", type=path_argument, default=None, help="folder for one MP4 per episode (must not exist)")
    expert.set_defaults(handler=_expert)


def _require_condition(condition: str) -> str:
    from lilac_robot.world.layout import CONDITIONS

    if condition not in CONDITIONS:
        raise UserInputError(f"unknown scene condition {condition!r}; choose one of: {', '.join(CONDITIONS)}")
    return condition


def _render(args: argparse.Namespace) -> int:
    require_task(args.task)
    require_seed(args.seed)
    _require_condition(args.condition)
    if args.out.suffix.lower() != ".png":
        raise UserInputError(f"--out must name a .png file, got {args.out}")
    require_file_output(args.out)
    from lilac_robot.world.render import Renderer, write_png
    from lilac_robot.world.scene import World

    world = World(args.seed, args.condition, args.task)
    renderer = Renderer(world, width=960, height=720, camera=args.camera)
    write_png(renderer.render(), args.out)
    renderer.close()
    print(f"wrote {args.out}")
    return 0


def _expert(args: argparse.Namespace) -> int:
    tasks = parse_tasks(args.task)
    _require_condition(args.condition)
    if args.seeds < 1:
        raise UserInputError(f"--seeds must be at least 1, got {args.seeds}")
    require_positive("rate", args.rate)
    from lilac_robot.robot.sim import substeps_per_period
    from lilac_robot.teleop.session import MAX_RATE_HZ

    substeps_per_period(args.rate)  # validates the rate before any output
    if args.rate > MAX_RATE_HZ:
        raise UserInputError(
            f"--rate {args.rate:g} Hz is above the session loop's {MAX_RATE_HZ:g} Hz, which the expert runs on; choose a lower rate"
        )
    if args.video is None:
        _run_expert_table(tasks, args, video_dir=None)
        return 0
    with atomic_directory(args.video, VIDEO_KIND) as video_dir:
        _run_expert_table(tasks, args, video_dir=video_dir)
    return 0


def _run_expert_table(tasks: tuple[str, ...], args: argparse.Namespace, video_dir: Path | None) -> None:
    from tqdm import tqdm

    from lilac_robot.teleop.expert_session import rollout
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.scene import World

    world = World(0, args.condition, tasks[0])
    for task in tasks:
        robot = SimRobot(world, control_rate_hz=args.rate, task=task)
        successes = 0
        causes: dict[str, int] = {}
        for seed in tqdm(range(args.seeds), desc=task, unit="episode", leave=False):
            result = _one_episode(robot, task, seed, video_dir, rollout)
            successes += result.success
            if result.failure_cause:
                causes[result.failure_cause] = causes.get(result.failure_cause, 0) + 1
        line = {"task": task, "success_rate": successes / args.seeds, "n": args.seeds, "failures": causes}
        print(json.dumps(line), flush=True)


def _one_episode(robot, task: str, seed: int, video_dir: Path | None, rollout):
    if video_dir is None:
        return rollout(robot, task, seed)
    from lilac_robot.world.render import Renderer, write_mp4

    renderer = Renderer(robot.world, width=480, height=360, camera="front")
    frames = [renderer.render()]
    result = rollout(robot, task, seed, frame_callback=lambda _robot: frames.append(renderer.render()))
    renderer.close()
    write_mp4(frames, video_dir / f"{task}_seed{seed:03d}.mp4", fps=int(round(robot.control_rate_hz)))
    return result
