"""The exemplar index, its threshold and the learned/table gates, with the real sentence encoder.

Training phrasings come from the packaged annotations; the held-out check uses the evaluation
vocabulary, whose sentences are disjoint from the training phrasings.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.data.annotations import load_phrasings
from lilac_robot.errors import UserInputError
from lilac_robot.intents import alpha_label
from lilac_robot.language.encoder import shared_encoder
from lilac_robot.language.exemplars import DISTRACTORS, ExemplarIndex, choose_threshold
from lilac_robot.language.gates import LearnedGate, TableGate, read_alpha_table
from lilac_robot.language.utterance import MAX_UTTERANCE_CHARS, screen_utterance
from lilac_robot.users.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def encoder():
    return shared_encoder()


@pytest.fixture(scope="module")
def training(encoder):
    phrasings = load_phrasings()
    texts = [t for intent in phrasings for t in phrasings[intent]]
    intents = tuple(intent for intent in phrasings for _ in phrasings[intent])
    return texts, intents, encoder.encode(texts)


@pytest.fixture(scope="module")
def index(training, encoder) -> ExemplarIndex:
    texts, intents, embeddings = training
    threshold, selection = choose_threshold(embeddings, intents, encoder.encode(list(DISTRACTORS)))
    return ExemplarIndex(tuple(texts), intents, embeddings, threshold, selection)


def test_embeddings_are_unit_rows_and_cached(encoder) -> None:
    first = encoder.encode(["move to the left", "put the banana in the basket"])
    assert first.shape == (2, encoder.dim) and first.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(first, axis=1), 1.0, atol=1e-5)
    assert np.array_equal(encoder.encode(["move to the left"])[0], first[0])


def test_threshold_separates_distractors_from_held_out_paraphrases(index, encoder) -> None:
    vocabulary = load_vocabulary()
    accepted = correct = total = 0
    for intent, sentences in vocabulary.phrasings.items():
        for sentence, embedding in zip(sentences, encoder.encode(list(sentences))):
            best = index.nearest(embedding, 1)[0]
            total += 1
            accepted += index.accepts(best.similarity)
            correct += best.intent == intent
    off_task = ["what is the capital of France", "please sing a song", "my cat is asleep", "quantum chromodynamics"]
    rejected = sum(not index.accepts(index.nearest(e, 1)[0].similarity) for e in encoder.encode(off_task))
    assert accepted / total >= 0.8, f"only {accepted}/{total} unseen paraphrases accepted at threshold {index.threshold:.2f}"
    assert correct / total >= 0.7
    assert rejected == len(off_task)
    assert index.selection["rejected_negatives"] == 1.0


def test_nearest_is_sorted_and_exact_match_is_first(index, training) -> None:
    texts, intents, embeddings = training
    neighbours = index.nearest(embeddings[5], 3)
    assert neighbours[0].exemplar == texts[5] and neighbours[0].intent == intents[5]
    assert neighbours[0].similarity == pytest.approx(1.0, abs=1e-5)
    assert [n.similarity for n in neighbours] == sorted((n.similarity for n in neighbours), reverse=True)


def test_index_round_trips_through_disk(index, tmp_path: Path) -> None:
    index.save(tmp_path)
    loaded = ExemplarIndex.load(tmp_path)
    assert loaded.utterances == index.utterances and loaded.intents == index.intents
    assert np.array_equal(loaded.embeddings, index.embeddings) and loaded.threshold == index.threshold
    (tmp_path / "exemplar_embeddings.npy").write_bytes(b"not numpy")
    with pytest.raises(UserInputError, match="exemplar index"):
        ExemplarIndex.load(tmp_path)


def test_learned_gate_labels_unseen_phrasings(training, encoder, tmp_path: Path) -> None:
    texts, intents, embeddings = training
    gate = LearnedGate.fit(embeddings, np.array([alpha_label(i) for i in intents]))
    vocabulary = load_vocabulary()
    sentences = [s for intent in vocabulary.phrasings for s in vocabulary.phrasings[intent]]
    labels = [alpha_label(intent) for intent in vocabulary.phrasings for _ in vocabulary.phrasings[intent]]
    predicted = [gate.alpha(s, e, "") for s, e in zip(sentences, encoder.encode(sentences))]
    assert set(predicted) <= {0.0, 0.5, 1.0}
    accuracy = np.mean(np.array(predicted) == np.array(labels))
    assert accuracy >= 0.8, f"learned gate accuracy on unseen phrasings {accuracy:.2f}"
    gate.save(tmp_path)
    reloaded = LearnedGate.load(tmp_path)
    assert [reloaded.alpha(s, e, "") for s, e in zip(sentences[:5], encoder.encode(sentences[:5]))] == predicted[:5]


def test_learned_gate_never_predicts_a_class_absent_from_training(training) -> None:
    _, _, embeddings = training
    gate = LearnedGate.fit(embeddings[:20], np.ones(20))
    assert {gate.alpha("", e, "") for e in embeddings} == {1.0}


def test_table_gate_looks_up_the_exemplar_then_falls_back(tmp_path: Path, training) -> None:
    _, _, embeddings = training
    fallback = LearnedGate.fit(embeddings[:20], np.zeros(20))
    table_path = tmp_path / "table.json"
    table_path.write_text(json.dumps({"go left": 0, "put the banana in the basket": 1}))
    gate = TableGate(read_alpha_table(table_path), fallback)
    assert gate.alpha("no, the other way, left", embeddings[0], "go left") == 0.0
    assert gate.alpha("banana to basket", embeddings[0], "put the banana in the basket") == 1.0
    assert gate.alpha("unknown", embeddings[0], "not in the table") == 0.0  # from the fallback
    table_path.write_text(json.dumps({"go left": 0.3}))
    with pytest.raises(UserInputError, match="0, 0.5 or 1"):
        read_alpha_table(table_path)


@pytest.mark.parametrize(
    ("raw", "reason"),
    [
        ("", "empty"),
        ("   \t\n ", "empty"),
        ("x" * (MAX_UTTERANCE_CHARS + 1), "long"),
        ("\x00\x01\x02\x03\x04abc", "binary"),
        (b"bytes", "text"),
    ],
)
def test_screening_refuses_with_a_reason(raw: object, reason: str) -> None:
    screened = screen_utterance(raw)
    assert screened.text is None and reason in screened.reason


def test_screening_cleans_but_keeps_words() -> None:
    assert screen_utterance("  no,\tmore   to the LEFT\x07 ").text == "no, more to the LEFT"
    assert screen_utterance("links bitte \ud800").text is not None
