"""`lilac demo`: render the scene and let the scripted expert solve one task (for now).

Writes a PNG of the scene as the episode ends and prints whether the task succeeded. The full
demo (a trained LILAC model driven by a simulated user) arrives with the evaluation work.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lilac_robot.cli._common import require_seed, require_task
from lilac_robot.errors import UserInputError
from lilac_robot.io import require_writable_parent


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="render the scene, run the expert on a task, write a PNG, print success")
    parser.add_argument("--task", default="pick-banana", help="task id (default pick-banana)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (non-negative)")
    parser.add_argument("--out", type=Path, default=Path("demo.png"), help="output PNG (default demo.png)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    task = require_task(args.task)
    require_seed(args.seed)
    if args.out.suffix.lower() != ".png":
        raise UserInputError(f"--out must name a .png file, got {args.out}")
    require_writable_parent(args.out)
    from lilac_robot.data.expert import rollout
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.render import Renderer, write_png

    robot = SimRobot(task=task)
    result = rollout(robot, task, args.seed)
    renderer = Renderer(robot.world, width=960, height=720, camera="front")
    write_png(renderer.render(), args.out)
    renderer.close()
    summary = {"task": task, "seed": args.seed, "success": result.success, "failure_cause": result.failure_cause, "sim_time_s": round(result.sim_time_s, 2), "image": str(args.out)}
    print(json.dumps(summary))
    return 0 if result.success else 1
