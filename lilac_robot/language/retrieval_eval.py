# Exercised by tests/test_retrieval_directions.py
"""How well an utterance parser understands a vocabulary of labelled paraphrases.

For sentences s with true intents t(s), a parser returns (intent p(s), accepted a(s)). Reported:

    accepted_rate             = #{a} / #all
    intent_accuracy_accepted  = #{a and p = t} / #{a}
    opposite_accepted         = #{a and p = opposite(t)}

where opposite(t) is the pure correction whose twist is -twist(t) (left/right, up/down,
forward/backward, twist-left/twist-right; `intents.correction_twist_base`). An accepted opposite
moves the arm the wrong way, which is worse than a rejection.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final

import numpy as np

from lilac_robot.intents import CORRECTION_IDS, correction_twist_base

OPPOSITE_INTENT: Final[dict[str, str]] = {
    a: b for a in CORRECTION_IDS for b in CORRECTION_IDS if np.allclose(correction_twist_base(a), -correction_twist_base(b))
}

# A parser under evaluation: sentence -> (intent or None, accepted).
Parser = Callable[[str], tuple[str | None, bool]]


def evaluate_retrieval(parse: Parser, phrasings: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """The figures of the module docstring for `parse` over {intent: [sentence, ...]}, plus every
    accepted mistake as {"utterance", "expected", "got"}."""
    total = accepted = correct = opposite = 0
    mistakes: list[dict[str, str | None]] = []
    for intent, sentences in phrasings.items():
        for sentence in sentences:
            predicted, is_accepted = parse(sentence)
            total += 1
            if not is_accepted:
                continue
            accepted += 1
            correct += predicted == intent
            opposite += predicted is not None and OPPOSITE_INTENT.get(intent) == predicted
            if predicted != intent:
                mistakes.append({"utterance": sentence, "expected": intent, "got": predicted})
    return {
        "utterances": total,
        "accepted": accepted,
        "accepted_rate": round(accepted / total, 4) if total else None,
        "intent_accuracy_accepted": round(correct / accepted, 4) if accepted else None,
        "opposite_accepted": opposite,
        "accepted_mistakes": mistakes,
    }
