# Exercised by tests/test_language_safety.py, tests/test_faults_arguments.py
"""`lilac parse --run R "utterance"...`: what a run understands each utterance as, one JSON per line.

Also home of the options and helpers `lilac gate` shares: gate choice, prompt backend, utterance input.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from lilac_robot.choices import GATE_NAMES
from lilac_robot.errors import UserInputError


def add_run_and_gate_arguments(parser: argparse.ArgumentParser, run_required: bool = True) -> None:
    """--run, --gate and the table/prompt options."""
    parser.add_argument("--run", type=Path, required=run_required, help="run directory (lilac train --out)")
    parser.add_argument("--gate", choices=GATE_NAMES, help="alpha gate (default: the run's, normally learned)")
    parser.add_argument("--table", type=Path, help="table gate: JSON object utterance -> 0, 0.5 or 1")
    parser.add_argument("--prompt-url", help="prompt gate: OpenAI-compatible base URL (else $LILAC_PROMPT_URL)")
    parser.add_argument("--prompt-model", help="prompt gate: model name (else $LILAC_PROMPT_MODEL)")
    parser.add_argument("--prompt-local", type=Path, help="prompt gate: folder of a local transformers causal language model")
    parser.add_argument("--prompt-timeout", type=float, default=10.0, help="prompt gate: seconds before falling back to the learned gate")


def prompt_backend(args: argparse.Namespace) -> Any:
    """The prompt backend the options name, or None when the prompt gate is not chosen."""
    if args.gate != "prompt":
        return None
    from lilac_robot.language.prompt_gate import OpenAICompatibleBackend, TransformersBackend

    if args.prompt_local is not None:
        return TransformersBackend(args.prompt_local)
    return OpenAICompatibleBackend(args.prompt_url, args.prompt_model, timeout_s=args.prompt_timeout)


def load_runtime(args: argparse.Namespace) -> Any:
    """The runtime (latent or imitation) of --run with the chosen gate."""
    from lilac_robot.models.networks import LATENT_KINDS
    from lilac_robot.models.runs import read_config
    from lilac_robot.models.runtime import ImitationRuntime, LatentActionRuntime

    kind = read_config(args.run).get("model", {}).get("kind")
    runtime_class = LatentActionRuntime if kind in LATENT_KINDS else ImitationRuntime
    return runtime_class.load(args.run, args.gate, table_path=args.table, prompt_backend=prompt_backend(args))


def utterances(values: list[str]) -> Iterator[str]:
    """The command-line utterances, or else one per line of standard input. Bytes that are not
    UTF-8 come through as lone surrogates (as Python decodes arguments), which parsing removes."""
    if values:
        yield from values
        return
    if sys.stdin is None or sys.stdin.isatty():
        raise UserInputError("give utterances as arguments or one per line on standard input")
    for line in getattr(sys.stdin, "buffer", sys.stdin):
        text = line.decode("utf-8", errors="surrogateescape") if isinstance(line, bytes) else line
        yield text.rstrip("\r\n")


def print_json_line(value: dict[str, Any]) -> None:
    """One JSON object per line in UTF-8 whatever the locale, flushed (so a pipe sees each answer
    at once); a lone surrogate that reached a value is written as "?" rather than invalid UTF-8."""
    line = (json.dumps(value, ensure_ascii=False) + "\n").encode("utf-8", errors="replace")
    buffer = getattr(sys.stdout, "buffer", None)
    if buffer is None:
        sys.stdout.write(line.decode("utf-8"))
        sys.stdout.flush()
        return
    sys.stdout.flush()
    buffer.write(line)
    buffer.flush()


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("parse", help="map utterances to exemplars, intents and alpha; one JSON object per line")
    add_run_and_gate_arguments(parser)
    parser.add_argument("utterance", nargs="*", help="utterances (default: one per line on stdin)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    runtime = load_runtime(args)
    for text in utterances(args.utterance):
        print_json_line(runtime.parse(text).to_json())
    return 0
