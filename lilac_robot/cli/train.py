"""`lilac train --model lilac|lila|nolang|imitation --data PATH --out runs/NAME`: train one model.

Every other flag is a `TrainConfig` setting, derived from its field (name, type, default, choices,
help), so the command line cannot drift from the config it fills.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import fields

from lilac_robot.cli._common import path_argument
from lilac_robot.errors import UserInputError
from lilac_robot.models.train_config import TrainConfig

FLAG_TYPES = {"int": int, "float": float, "str": str}  # TrainConfig's field annotations (strings under postponed evaluation)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("train", help="train LILAC, a baseline or imitation on a dataset; writes a run directory")
    parser.add_argument("--data", required=True, type=path_argument, help="dataset folder (lilac data generate / import-lila)")
    parser.add_argument("--out", required=True, type=path_argument, help="new run directory, e.g. runs/lilac")
    for setting in fields(TrainConfig):  # one flag per setting, as TrainConfig declares it
        required = setting.name == "model"  # a run's model is always said, never defaulted
        default = "" if required else f"default {setting.default}"
        parser.add_argument(
            f"--{setting.name.replace('_', '-')}",
            type=FLAG_TYPES[str(setting.type)],
            required=required,
            default=None if required else setting.default,
            choices=setting.metadata["choices"],
            help="; ".join(part for part in (setting.metadata["help"], default) if part).replace("%", "%%"),  # argparse formats help with %
        )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out run (one lilac train wrote, holding nothing else) once the new run is complete",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="do not write TensorBoard event files into the run folder")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.cli._common import require_seed
    from lilac_robot.data.dataset import is_complete, read_episodes, read_manifest
    from lilac_robot.folders import check_output_folder
    from lilac_robot.models.runs import RUN_FILES, RUN_KIND
    from lilac_robot.models.training import train

    require_seed(args.seed)
    config = TrainConfig(**{setting.name: getattr(args, setting.name) for setting in fields(TrainConfig)})
    config.validate()
    if os.path.lexists(args.out) and not args.force:
        raise UserInputError(f"{args.out} already exists; choose a new --out folder or pass --force to replace it")
    check_output_folder(args.out, RUN_KIND, replace=args.force, inputs=[args.data], legacy_files=RUN_FILES)
    episodes = read_episodes(args.data)
    if args.data.is_dir() and not is_complete(read_manifest(args.data)):
        print(
            f"lilac: note: {args.data} is incomplete (its generation was interrupted); lilac data generate --resume --out {args.data} finishes it",
            file=sys.stderr,
        )
    metrics = train(
        episodes,
        config,
        args.out,
        dataset_name=str(args.data),
        progress=not args.quiet,
        replace=args.force,
        inputs=[args.data],
        tensorboard=not args.no_tensorboard,
    )
    summary = {k: v for k, v in metrics.items() if k != "history"}
    print(json.dumps({"run": str(args.out), **summary}, indent=2, sort_keys=True))
    return 0
