"""Training phrasings and the evaluation vocabulary: coverage, counts, and disjointness."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.data.annotations import load_phrasings, normalize_phrasing, sample_utterances
from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, TASK_IDS, alpha_label

VOCABULARY = Path(__file__).resolve().parents[1] / "lilac_robot" / "users" / "vocabulary.json"
HELDOUT_VOCABULARY = Path(__file__).resolve().parents[1] / "docs" / "results" / "heldout_vocabulary.json"


def test_every_intent_has_enough_distinct_phrasings():
    phrasings = load_phrasings()
    assert set(phrasings) == set(INTENT_IDS)
    for intent, texts in phrasings.items():
        distinct = {normalize_phrasing(t) for t in texts}
        assert len(distinct) == len(texts), f"duplicate phrasings for {intent}"
        assert len(distinct) >= (12 if intent in TASK_IDS else 8), intent


def test_no_phrasing_is_shared_between_two_intents():
    owners: dict[str, str] = {}
    for intent, texts in load_phrasings().items():
        for text in texts:
            key = normalize_phrasing(text)
            assert owners.setdefault(key, intent) == intent, f"{text!r} belongs to {owners[key]} and {intent}"


def test_evaluation_vocabulary_is_disjoint_from_training_and_covers_every_intent():
    vocabulary = json.loads(VOCABULARY.read_text())
    training = {normalize_phrasing(t) for texts in load_phrasings().values() for t in texts}
    for intent in INTENT_IDS:
        texts = vocabulary[intent]
        assert len({normalize_phrasing(t) for t in texts}) >= 6, intent
        seen = [t for t in texts if normalize_phrasing(t) in training]
        assert not seen, f"evaluation phrasings of {intent} appear in training: {seen}"
    ambiguous = vocabulary["ambiguous"]
    assert set(ambiguous) == set(TASK_IDS)
    for task, texts in ambiguous.items():
        assert len(texts) >= 3, task
        assert not [t for t in texts if normalize_phrasing(t) in training], task
    assert set(vocabulary) == set(INTENT_IDS) | {"ambiguous"}


def test_the_heldout_paraphrases_of_results_md_share_no_sentence_with_training_or_the_default_vocabulary():
    """docs/results.md evaluates with docs/results/heldout_vocabulary.json as the unseen paraphrases."""
    heldout = json.loads(HELDOUT_VOCABULARY.read_text())
    assert set(heldout) == set(INTENT_IDS) | {"ambiguous"}
    sentences = [t for intent in INTENT_IDS for t in heldout[intent]] + [t for texts in heldout["ambiguous"].values() for t in texts]
    default = json.loads(VOCABULARY.read_text())
    known = {normalize_phrasing(t) for texts in load_phrasings().values() for t in texts}
    known |= {normalize_phrasing(t) for intent in INTENT_IDS for t in default[intent]}
    known |= {normalize_phrasing(t) for texts in default["ambiguous"].values() for t in texts}
    assert len(sentences) >= 90 and not [t for t in sentences if normalize_phrasing(t) in known]


def test_training_phrasings_are_not_lila_crowd_sentences(lila_dir: Path):
    crowd = set()
    for jsonl in lila_dir.glob("*/*.jsonl"):
        for line in jsonl.read_text().splitlines():
            crowd.update(normalize_phrasing(s) for s in json.loads(line)["language"])
    assert len(crowd) > 50
    copied = [t for texts in load_phrasings().values() for t in texts if normalize_phrasing(t) in crowd]
    assert not copied


def test_samples_are_distinct_phrasings_of_the_intent_with_its_alpha():
    phrasings = load_phrasings()
    utterances = sample_utterances(phrasings, "tilt-cup", 4, np.random.default_rng(0))
    assert len({u.text for u in utterances}) == 4
    assert all(u.text in phrasings["tilt-cup"] and u.intent == "tilt-cup" and u.alpha == alpha_label("tilt-cup") for u in utterances)
    assert len(sample_utterances(phrasings, "up", 100, np.random.default_rng(0))) == len(phrasings["up"])


def test_edited_file_with_too_few_phrasings_or_unknown_ids_is_refused(tmp_path: Path):
    phrasings = load_phrasings()
    short = dict(phrasings, left=phrasings["left"][:3])
    (tmp_path / "short.json").write_text(json.dumps(short))
    with pytest.raises(UserInputError, match="3 distinct phrasings for 'left'; it needs at least 8"):
        load_phrasings(tmp_path / "short.json")
    (tmp_path / "extra.json").write_text(json.dumps(dict(phrasings, wave=["wave hello"] * 8)))
    with pytest.raises(UserInputError, match="unknown intent id 'wave'"):
        load_phrasings(tmp_path / "extra.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(UserInputError, match="not valid JSON"):
        load_phrasings(tmp_path / "broken.json")
