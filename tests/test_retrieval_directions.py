"""Utterance retrieval tells opposite directions apart (real sentence encoder, real phrasings).

The index is built from the packaged training phrasings; the evaluation vocabulary holds unseen
paraphrases. Plain nearest-exemplar retrieval accepts "more to the right side" as `left`; the
intent classifier must not accept any opposite direction.
"""

from __future__ import annotations

import numpy as np
import pytest

from lilac_robot.data.annotations import load_phrasings
from lilac_robot.errors import UserInputError
from lilac_robot.intents import alpha_label
from lilac_robot.language.encoder import TRACE_TOLERANCE, shared_encoder
from lilac_robot.language.exemplars import ExemplarIndex, build_index
from lilac_robot.language.gates import LearnedGate
from lilac_robot.language.intent_classifier import CLASSIFIER_FILE, IntentClassifier
from lilac_robot.language.retrieval_eval import OPPOSITE_INTENT, evaluate_retrieval
from lilac_robot.language.parser import UtteranceParser
from lilac_robot.users.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def encoder():
    return shared_encoder()


@pytest.fixture(scope="module")
def index(encoder) -> ExemplarIndex:
    phrasings = load_phrasings()
    utterances = tuple(t for intent in phrasings for t in phrasings[intent])
    intents = tuple(intent for intent in phrasings for _ in phrasings[intent])
    return build_index(utterances, intents, encoder)


def _parser(index: ExemplarIndex, encoder, **options) -> UtteranceParser:
    gate = LearnedGate.fit(index.embeddings, np.array([alpha_label(i) for i in index.intents]))
    return UtteranceParser(index, gate, encoder, **options)


def _evaluate(parser: UtteranceParser) -> dict:
    def parse(sentence: str) -> tuple[str | None, bool]:
        result = parser.parse(sentence)
        return result.intent, result.accepted

    return evaluate_retrieval(parse, load_vocabulary().phrasings)


def test_opposites_are_the_four_direction_pairs() -> None:
    assert OPPOSITE_INTENT == {
        "left": "right",
        "right": "left",
        "forward": "backward",
        "backward": "forward",
        "up": "down",
        "down": "up",
        "twist-left": "twist-right",
        "twist-right": "twist-left",
    }


def test_no_opposite_direction_is_accepted_on_unseen_paraphrases(index, encoder) -> None:
    report = _evaluate(_parser(index, encoder))
    assert report["opposite_accepted"] == 0, report["accepted_mistakes"]
    assert report["intent_accuracy_accepted"] >= 0.95, report["accepted_mistakes"]
    assert report["accepted_rate"] >= 0.8


def test_the_classifier_alone_fixes_what_nearest_retrieval_gets_wrong(index, encoder) -> None:
    nearest = _evaluate(_parser(index, encoder, intent_rule="nearest", lexical=False))
    classifier = _evaluate(_parser(index, encoder, lexical=False))
    assert nearest["opposite_accepted"] > 0  # the defect this guards against is real on this encoder
    assert classifier["opposite_accepted"] == 0 and classifier["intent_accuracy_accepted"] >= 0.95


def test_matched_exemplar_belongs_to_the_chosen_intent(index, encoder) -> None:
    result = _parser(index, encoder).parse("more to the right side")
    assert result.accepted and result.intent == "right"
    assert index.intents[index.row_of(result.exemplar)] == "right"
    assert result.similarity == pytest.approx(
        float(index.embeddings[index.row_of(result.exemplar)] @ encoder.encode(["more to the right side"])[0]), abs=1e-5
    )
    assert 0.0 < result.intent_confidence <= 1.0


def test_the_consistency_check_refuses_a_wrong_direction_and_says_why(index, encoder) -> None:
    # A classifier that always answers "left" stands in for a wrong prediction the check must catch.
    always_left = IntentClassifier(
        index.classifier.intents,
        np.zeros_like(index.classifier.weights),
        np.where(np.array(index.classifier.intents) == "left", 10.0, 0.0).astype(np.float32),
    )
    wrong = ExemplarIndex(index.utterances, index.intents, index.embeddings, index.threshold, index.selection, always_left)
    result = _parser(wrong, encoder).parse("a bit more to the right please")
    assert not result.accepted and result.alpha is None and "'right'" in result.reason


def test_classifier_round_trips_and_old_indices_still_load(index, tmp_path) -> None:
    index.save(tmp_path)
    loaded = ExemplarIndex.load(tmp_path)
    assert loaded.classifier.intents == index.classifier.intents
    assert np.array_equal(loaded.classifier.weights, index.classifier.weights)
    (tmp_path / CLASSIFIER_FILE).unlink()  # a run written before the classifier existed
    refitted = ExemplarIndex.load(tmp_path)
    np.testing.assert_allclose(refitted.classifier.weights, index.classifier.weights, atol=1e-5)
    (tmp_path / CLASSIFIER_FILE).write_bytes(b"not safetensors")
    with pytest.raises(UserInputError, match="intent classifier"):
        ExemplarIndex.load(tmp_path)


def test_single_sentence_fast_path_matches_sentence_transformers(encoder) -> None:
    assert encoder.traced  # the fast path is in use on this machine's torch
    sentences = ["a", "nudge it left", "please put the banana into the fruit basket and then tilt the cup", "links bitte " * 40]
    fast = np.stack([encoder._forward_one(s) for s in sentences])
    reference = encoder._model.encode(sentences, normalize_embeddings=True, convert_to_numpy=True, show_progress_bar=False)
    assert np.max(np.abs(fast - reference)) <= TRACE_TOLERANCE
