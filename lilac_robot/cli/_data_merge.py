"""`lilac data merge SRC[:KINDS] ... --out DIR`: one dataset from the episodes of several (`data/merge.py`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from lilac_robot.choices import EPISODE_KINDS
from lilac_robot.cli._common import path_argument


def register_merge(commands: argparse._SubParsersAction) -> None:
    merge = commands.add_parser(
        "merge",
        help="one dataset from the episodes of several (e.g. a LILA import plus corrections generated in its twin)",
    )
    merge.add_argument(
        "sources",
        nargs="+",
        metavar="SRC[:KINDS]",
        help="a dataset folder, optionally followed by ':' and the comma-separated episode kinds to take from it "
        f"({', '.join(EPISODE_KINDS)}; default: all), e.g. data/twin:correction",
    )
    merge.add_argument("--out", type=path_argument, required=True, help="new dataset folder to write")
    merge.add_argument("--json", action="store_true", help="print the report as one JSON object")
    merge.set_defaults(handler=_merge)


def parse_source(text: str) -> tuple[Path, frozenset[str]]:
    """'PATH' or 'PATH:KIND,KIND' -> (PATH, kinds); a suffix that names no kinds is part of the path."""
    path, sep, suffix = text.rpartition(":")
    kinds = frozenset(k.strip() for k in suffix.split(",") if k.strip())
    if sep and kinds and kinds <= set(EPISODE_KINDS):
        return Path(path), kinds
    return Path(text), frozenset(EPISODE_KINDS)


def _merge(args: argparse.Namespace) -> int:
    from lilac_robot.data.merge import merge_datasets

    report = merge_datasets([parse_source(text) for text in args.sources], args.out)
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 0
    for source in report["sources"]:
        print(f"{source['path']}: {source['episodes']} episodes ({', '.join(source['kinds'])})")
    print(f"wrote {report['episodes']} episodes to {args.out}")
    return 0
