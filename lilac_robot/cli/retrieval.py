"""`lilac retrieval [--run R] [--vocab V]`: how well utterance retrieval understands a vocabulary.

Prints one JSON object: for each way of choosing the intent ("nearest": the nearest exemplar's;
"classifier": the intent classifier's) with and without the lexical reading and consistency check
(`language.reading`, `language.consistency`), the accepted rate, the intent accuracy of accepted
utterances and the number of accepted utterances mapped to the opposite correction
(`language.retrieval_eval`). "classifier+lexical" is what runs use.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

CONFIGURATIONS: tuple[tuple[str, str, bool], ...] = (
    ("nearest", "nearest", False),
    ("nearest+lexical", "nearest", True),
    ("classifier", "classifier", False),
    ("classifier+lexical", "classifier", True),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "retrieval", help="measure utterance retrieval (accepted, intent accuracy, opposite directions) on a vocabulary"
    )
    parser.add_argument(
        "--run", type=Path, help="run directory whose exemplar index to measure (default: an index of the packaged training phrasings)"
    )
    parser.add_argument("--vocab", type=Path, help="labelled paraphrases, vocabulary format (default: lilac_robot/users/vocabulary.json)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from lilac_robot.data.annotations import load_phrasings
    from lilac_robot.intents import alpha_label
    from lilac_robot.language.encoder import shared_encoder
    from lilac_robot.language.exemplars import build_index
    from lilac_robot.language.gates import LearnedGate
    from lilac_robot.language.retrieval_eval import evaluate_retrieval
    from lilac_robot.models.runs import load_run
    from lilac_robot.language.parser import UtteranceParser
    from lilac_robot.users.vocabulary import load_vocabulary

    vocabulary = load_vocabulary(args.vocab)
    encoder = shared_encoder()
    if args.run is not None:
        run = load_run(args.run)
        index, gate, source = run.index, run.learned_gate, f"run {args.run}"
        encoder.remember(index.utterances, index.embeddings)
    else:
        phrasings = load_phrasings()
        utterances = tuple(t for intent in phrasings for t in phrasings[intent])
        intents = tuple(intent for intent in phrasings for _ in phrasings[intent])
        index = build_index(utterances, intents, encoder)
        gate = LearnedGate.fit(index.embeddings, np.array([alpha_label(i) for i in intents]))
        source = "packaged training phrasings (lilac_robot/data/annotations/phrasings.json)"
    results: dict[str, Any] = {}
    for name, rule, lexical in CONFIGURATIONS:
        parser = UtteranceParser(index, gate, encoder, intent_rule=rule, lexical=lexical)

        def parse(sentence: str, parser: UtteranceParser = parser) -> tuple[str | None, bool]:
            result = parser.parse(sentence)
            return result.intent, result.accepted

        results[name] = evaluate_retrieval(parse, vocabulary.phrasings)
    report = {
        "exemplars": source,
        "exemplar_count": index.size,
        "threshold": round(index.threshold, 4),
        "vocabulary": str(args.vocab) if args.vocab else "lilac_robot/users/vocabulary.json",
        "configurations": results,
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }
    print(json.dumps(report, indent=2))
    return 0
