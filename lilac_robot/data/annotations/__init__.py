"""Language annotations: the training phrasings of every intent, shipped as an editable JSON file.

`phrasings.json` maps each intent id to the sentences a person might say for it, written for this
project (none copied from the crowd-sourced LILA sentences). Generated episodes are annotated with a
random sample of their intent's phrasings. The evaluation vocabulary
(`lilac_robot/users/vocabulary.json`) holds different sentences, so evaluation speaks paraphrases
the models never saw.
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import numpy as np

from lilac_robot.data.episode import Utterance, make_utterance
from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, TASK_IDS

MIN_PHRASINGS_PER_INSTRUCTION = 12
MIN_PHRASINGS_PER_CORRECTION = 8
DEFAULT_PHRASINGS_FILE = "phrasings.json"


def normalize_phrasing(text: str) -> str:
    """Lower-case, punctuation dropped, whitespace collapsed: the form used to compare phrasings."""
    return " ".join(re.sub(r"[^\w\s']", " ", text.lower()).split())


def load_phrasings(path: Path | None = None) -> dict[str, list[str]]:
    """{intent id: [phrasing, ...]} from `path` (default: the packaged `phrasings.json`), validated.

    Every intent id must be present with at least 12 distinct phrasings for a task instruction
    and at least 8 for a correction or in-between intent; unknown ids are refused.
    """
    if path is None:
        source = resources.files(__name__).joinpath(DEFAULT_PHRASINGS_FILE)
        where = DEFAULT_PHRASINGS_FILE
        text = source.read_text(encoding="utf-8")
    else:
        where = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as error:
            raise UserInputError(f"cannot read the phrasings file {path} ({error.strerror}); check the path") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as error:
        raise UserInputError(f"{where} is not valid JSON ({error.msg} at line {error.lineno}); fix the file") from None
    if not isinstance(raw, dict):
        raise UserInputError(f"{where} must map intent ids to lists of phrasings")
    unknown = sorted(set(raw) - set(INTENT_IDS))
    if unknown:
        raise UserInputError(f"{where} has unknown intent id {unknown[0]!r}; valid ids are: {', '.join(INTENT_IDS)}")
    phrasings: dict[str, list[str]] = {}
    for intent in INTENT_IDS:
        values = raw.get(intent)
        if not isinstance(values, list) or not all(isinstance(v, str) and v.strip() for v in values):
            raise UserInputError(f"{where} needs a list of non-empty phrasings for intent {intent!r}")
        minimum = MIN_PHRASINGS_PER_INSTRUCTION if intent in TASK_IDS else MIN_PHRASINGS_PER_CORRECTION
        distinct = {normalize_phrasing(v) for v in values}
        if len(distinct) < minimum:
            raise UserInputError(f"{where} has {len(distinct)} distinct phrasings for {intent!r}; it needs at least {minimum}")
        phrasings[intent] = [v.strip() for v in values]
    return phrasings


def sample_utterances(phrasings: dict[str, list[str]], intent: str, count: int, rng: np.random.Generator) -> list[Utterance]:
    """`count` distinct phrasings of `intent` drawn uniformly without replacement (all if fewer)."""
    options = phrasings[intent]
    chosen = rng.choice(len(options), size=min(count, len(options)), replace=False)
    return [make_utterance(options[i], intent) for i in sorted(chosen)]
