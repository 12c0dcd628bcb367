# Exercised by tests/test_train.py
"""`lilac gate --run R [--gate learned|prompt|table] "utterance"...`: the alpha each utterance gets.

`lilac gate annotate DATA --run R --gate prompt --out table.json` asks the gate for every distinct
utterance of a dataset and writes the utterance -> alpha table the `table` gate reads. (An
utterance that is literally "annotate" can still be gated: pass it on standard input.)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lilac_robot.cli._common import path_argument
from lilac_robot.cli.parse import add_run_and_gate_arguments, load_runtime, print_json_line, utterances
from lilac_robot.errors import UserInputError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("gate", help="alpha (1 instruction, 0.5 in-between, 0 correction) of utterances; or 'annotate DATA'")
    add_run_and_gate_arguments(parser)
    parser.add_argument("--out", type=path_argument, help="annotate: where to write the utterance -> alpha JSON table")
    parser.add_argument("utterance", nargs="*", help="utterances (default: stdin), or: annotate DATA")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    if args.utterance and args.utterance[0] == "annotate":
        return _annotate(args)
    runtime = load_runtime(args)
    for text in utterances(args.utterance):
        print_json_line(runtime.parser.gate_value(text))
    return 0


def _annotate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.io import write_json_atomic

    if len(args.utterance) != 2:
        raise UserInputError("usage: lilac gate annotate DATA --run R --gate prompt --out table.json (one dataset folder)")
    if args.out is None:
        raise UserInputError("annotate needs --out FILE.json for the utterance -> alpha table")
    episodes = read_episodes(Path(args.utterance[1]))
    runtime = load_runtime(args)
    texts = sorted({u.text for e in episodes for u in e.utterances})
    table: dict[str, float] = {}
    fallbacks = 0
    for text in tqdm(texts, desc=f"annotate ({runtime.gate.name} gate)", unit="utterance"):
        value = runtime.parser.gate_value(text)
        if value["alpha"] is not None:
            table[text] = value["alpha"]
            fallbacks += "->" in value["gate"]
    write_json_atomic(args.out, table)
    print_json_line({"out": str(args.out), "utterances": len(table), "fallbacks": fallbacks, "gate": runtime.gate.name})
    return 0
