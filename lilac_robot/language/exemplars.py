# Exercised by tests/test_language_index_and_gates.py, tests/test_console_parts.py
"""The exemplar index ("unnatural language processing", Marzoev et al. 2020).

A model trained on a few hundred utterances must not be fed embeddings it has never seen, so every
run-time utterance u is projected onto its nearest training utterance e* by cosine similarity,

    e* = argmax_e  <emb(u), emb(e)>     (embeddings are unit vectors, so this is the cosine),

and the model is conditioned on emb(e*). The match is *accepted* when the similarity reaches the
index's threshold; a rejected utterance never changes the control space, and the caller reports
the closest exemplars instead.

Which intent (`match`, rule "classifier", the default): the plain nearest neighbour confuses
sentences that differ in one direction word ("more to the right side" -> "a bit more to the left",
0.80), so the intent is decided by a softmax-regression classifier trained on all exemplar
embeddings (`language.intent_classifier`), and e* is the nearest exemplar *of that intent*:

    c* = argmax_c p(c | emb(u)),     e* = argmax_{e : intent(e) = c*} <emb(u), emb(e)>,

with `similarity` = <emb(u), emb(e*)> compared to the threshold as before. Rule "nearest" is the
plain nearest neighbour (c* = intent of the overall nearest exemplar), kept for comparison.

Choosing the threshold (`choose_threshold`): every training utterance is held out in turn and
matched against the others (leave-one-out). A held-out paraphrase whose nearest neighbour names the
same intent should be accepted; every off-task distractor sentence (`DISTRACTORS`) should be
rejected. The threshold maximises the balanced accuracy (TPR + TNR) / 2 of that decision, taking
the middle of the best interval. Held-out paraphrases matched to the *wrong* intent are counted in
the report ("confusions") but do not move the threshold: their similarities ("more to the right"
vs "a bit more to the left", 0.8) overlap the correct matches, so no threshold separates them and
including them would reject most correct paraphrases too; they are a limit of retrieval itself.

Taught phrases (`language.teaching`): a person may teach the index a phrase p for an intent c.
It becomes one more row (its embedding, intent c) that the classifier is refitted on, and it
*stands for* a training exemplar: the one of intent c nearest to it, e_c(p). When the match e*
is a taught row, `match` returns e_c(p) as the exemplar (what the model is conditioned on, so the
model never sees an embedding it was not trained with) and p as `taught`; the similarity is the
one to p. Taught rows come after the N_train training rows.

On disk (inside a run directory): `exemplars.json` (utterances, intents, threshold, how it was
chosen), `exemplar_embeddings.npy` (N, dim) float32, row i embedding utterance i, and
`intent_classifier.safetensors`. A run written before the classifier existed has no such file;
its classifier is fitted from the stored embeddings when it is loaded (deterministic, < 1 s).
Taught phrases live in versions beside them (`language.teaching`); these files never change.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, NamedTuple

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.io import atomic_path, write_json_atomic
from lilac_robot.language.intent_classifier import CLASSIFIER_FILE, IntentClassifier

INDEX_FILE: Final[str] = "exemplars.json"
EMBEDDINGS_FILE: Final[str] = "exemplar_embeddings.npy"
# Used only when no utterance has a same-intent paraphrase to hold out.
FALLBACK_THRESHOLD: Final[float] = 0.6
if TYPE_CHECKING:
    from lilac_robot.language.encoder import SentenceEncoder

INTENT_RULES: Final[tuple[str, ...]] = ("classifier", "nearest")

log = logging.getLogger(__name__)

# Sentences a person might say near the robot that name no intent; they must be rejected.
DISTRACTORS: Final[tuple[str, ...]] = (
    "what time is it",
    "tell me a joke",
    "how is the weather today",
    "I am hungry",
    "turn on the lights",
    "play some music",
    "who won the game last night",
    "call my mother",
    "hello there",
    "thank you very much",
    "this is a test",
    "the sky is blue",
    "what is your name",
    "open the window",
    "read me the news",
    "how old are you",
    "set an alarm for seven",
    "I like trains",
    "where is the nearest station",
    "order a pizza",
)


class Neighbour(NamedTuple):
    """One retrieved exemplar: its text, its intent id and its cosine similarity to the query."""

    exemplar: str
    intent: str
    similarity: float


class Match(NamedTuple):
    """What an utterance is matched to: the exemplar e*, its intent c*, their cosine similarity and
    the classifier's confidence p(c* | emb(u)) (None under the "nearest" rule). When the nearest
    row of c* is a taught phrase, `taught` is that phrase and `exemplar` the training exemplar it
    stands for (the similarity is the one to the phrase)."""

    exemplar: str
    intent: str
    similarity: float
    confidence: float | None
    taught: str | None = None


@dataclass(frozen=True)
class ExemplarIndex:
    """Training utterances with their intents and unit embeddings, the acceptance threshold and the
    intent classifier (fitted on the embeddings when none is given)."""

    utterances: tuple[str, ...]
    intents: tuple[str, ...]
    embeddings: np.ndarray  # (N, dim) float32, unit rows
    threshold: float
    selection: dict[str, Any] = field(default_factory=dict)
    classifier: IntentClassifier | None = None
    stands_for: dict[str, str] = field(default_factory=dict)
    """Taught phrase -> the training exemplar it stands for (module docstring); the last rows."""

    def __post_init__(self) -> None:
        if len(self.utterances) != len(self.intents) or self.embeddings.shape[0] != len(self.utterances):
            raise ValueError("an exemplar index needs one intent and one embedding row per utterance")
        if len(set(self.utterances)) != len(self.utterances):
            raise ValueError("exemplar utterances must be distinct")
        if set(self.utterances[self.training_size :]) != set(self.stands_for) or not set(self.stands_for.values()) <= set(
            self.utterances[: self.training_size]
        ):
            raise ValueError("taught phrases must be the last rows of an index and stand for its training exemplars")
        if self.classifier is None and self.size:
            object.__setattr__(self, "classifier", IntentClassifier.fit(self.embeddings, self.intents))
        elif self.classifier is not None and (
            set(self.classifier.intents) != set(self.intents) or self.classifier.weights.shape[0] != self.embeddings.shape[1]
        ):
            raise ValueError("the intent classifier was trained on other intents or embeddings than the exemplars")

    @property
    def size(self) -> int:
        """N, the number of exemplars (taught phrases included)."""
        return len(self.utterances)

    @property
    def training_size(self) -> int:
        """N_train, the number of training exemplars (the rows before the taught phrases)."""
        return len(self.utterances) - len(self.stands_for)

    def row_of(self, exemplar: str) -> int:
        """The embedding row of an exemplar text (KeyError if it is not in the index)."""
        return self._rows[exemplar]

    @cached_property
    def _rows(self) -> dict[str, int]:
        return {u: i for i, u in enumerate(self.utterances)}

    def nearest(self, embedding: np.ndarray, k: int = 3) -> list[Neighbour]:
        """The k exemplars most similar to a unit `embedding` (dim,), most similar first."""
        similarities = self.embeddings @ np.asarray(embedding, dtype=np.float32)
        k = min(k, self.size)
        top = np.argpartition(-similarities, k - 1)[:k]
        top = top[np.argsort(-similarities[top], kind="stable")]
        return [Neighbour(self.utterances[i], self.intents[i], float(similarities[i])) for i in top]

    @cached_property
    def _rows_by_intent(self) -> dict[str, np.ndarray]:
        return {intent: np.flatnonzero(np.asarray(self.intents) == intent) for intent in set(self.intents)}

    def match(self, embedding: np.ndarray, rule: str = "classifier") -> Match:
        """The exemplar and intent a unit `embedding` (dim,) is matched to (see the module docstring)."""
        if rule not in INTENT_RULES:
            raise ValueError(f"unknown intent rule {rule!r}; choose one of {INTENT_RULES}")
        similarities = self.embeddings @ np.asarray(embedding, dtype=np.float32)
        if rule == "nearest" or self.classifier is None:
            best = int(np.argmax(similarities))
            intent, confidence = self.intents[best], None
        else:
            intent, confidence = self.classifier.predict(embedding)
            rows = self._rows_by_intent[intent]
            best = int(rows[np.argmax(similarities[rows])])
        nearest = self.utterances[best]
        if nearest in self.stands_for:
            return Match(self.stands_for[nearest], intent, float(similarities[best]), confidence, nearest)
        return Match(nearest, intent, float(similarities[best]), confidence)

    def accepts(self, similarity: float) -> bool:
        """Whether a match this similar is accepted (similarity >= threshold)."""
        return bool(similarity >= self.threshold)

    def save(self, directory: Path) -> None:
        """Write `exemplars.json`, `exemplar_embeddings.npy` and the classifier into `directory` (atomically each)."""
        if self.stands_for:
            raise ValueError("an index with taught phrases is saved as an index version (language.teaching), never over a run's exemplars")
        directory = Path(directory)
        if self.classifier is not None:
            self.classifier.save(directory)
        with atomic_path(directory / EMBEDDINGS_FILE) as tmp:
            with open(tmp, "wb") as handle:
                np.save(handle, np.asarray(self.embeddings, dtype=np.float32), allow_pickle=False)
        write_json_atomic(
            directory / INDEX_FILE,
            {"utterances": list(self.utterances), "intents": list(self.intents), "threshold": self.threshold, "selection": self.selection},
        )

    @classmethod
    def load(cls, directory: Path) -> ExemplarIndex:
        """Read an index written by `save`; one sentence on a missing or inconsistent file."""
        directory = Path(directory)
        try:
            meta = json.loads((directory / INDEX_FILE).read_text(encoding="utf-8"))
            embeddings = np.load(directory / EMBEDDINGS_FILE, allow_pickle=False)
            classifier = IntentClassifier.load(directory) if (directory / CLASSIFIER_FILE).is_file() else None
            if classifier is None and meta["utterances"]:
                log.info(
                    "%s has no %s (written before intent classification); fitting it from the stored exemplars", directory, CLASSIFIER_FILE
                )
            return cls(
                tuple(meta["utterances"]),
                tuple(meta["intents"]),
                embeddings.astype(np.float32),
                float(meta["threshold"]),
                meta.get("selection", {}),
                classifier,
            )
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise UserInputError(f"the exemplar index in {directory} is missing or damaged ({error}); retrain the run") from None


def choose_threshold(embeddings: np.ndarray, intents: tuple[str, ...], distractor_embeddings: np.ndarray) -> tuple[float, dict[str, Any]]:
    """The acceptance threshold from leave-one-out paraphrases and distractors (see module docstring).

    Returns the threshold and a report (counts and the balanced accuracy reached) to store with it.
    """
    embeddings = np.asarray(embeddings, dtype=np.float64)
    similarities = embeddings @ embeddings.T
    np.fill_diagonal(similarities, -np.inf)
    nearest = np.argmax(similarities, axis=1) if len(intents) > 1 else np.zeros(len(intents), dtype=int)
    best = similarities[np.arange(len(intents)), nearest] if len(intents) > 1 else np.full(len(intents), -np.inf)
    same_intent = np.array([intents[i] == intents[j] for i, j in enumerate(nearest)], dtype=bool)
    positives = best[same_intent & np.isfinite(best)]
    confusions = int(np.sum(~same_intent & np.isfinite(best)))
    negatives = (
        np.max(np.asarray(distractor_embeddings, dtype=np.float64) @ embeddings.T, axis=1) if len(distractor_embeddings) else np.zeros(0)
    )
    report: dict[str, Any] = {
        "method": "leave-one-out paraphrases vs distractors",
        "positives": int(len(positives)),
        "negatives": int(len(negatives)),
        "confusions": confusions,
    }
    if len(positives) == 0:
        report.update(method="fallback (no same-intent paraphrases to hold out)", balanced_accuracy=None)
        return FALLBACK_THRESHOLD, report
    candidates = np.unique(np.concatenate([positives, negatives]))
    cuts = np.concatenate([[candidates[0] - 1e-6], (candidates[:-1] + candidates[1:]) / 2.0, [candidates[-1] + 1e-6]])
    tpr = (positives[None, :] >= cuts[:, None]).mean(axis=1)
    tnr = (negatives[None, :] < cuts[:, None]).mean(axis=1) if len(negatives) else np.ones_like(cuts)
    balanced = (tpr + tnr) / 2.0
    if not len(negatives):
        # Nothing to reject: accept every held-out paraphrase, with the lowest one as the bar.
        chosen = float(np.min(positives))
    else:
        winners = np.flatnonzero(balanced >= balanced.max() - 1e-12)
        chosen = float(cuts[winners[len(winners) // 2]])
    report.update(
        balanced_accuracy=float(balanced.max()),
        accepted_paraphrases=float((positives >= chosen).mean()),
        rejected_negatives=float((negatives < chosen).mean()) if len(negatives) else None,
    )
    return chosen, report


def build_index(utterances: tuple[str, ...], intents: tuple[str, ...], encoder: SentenceEncoder) -> ExemplarIndex:
    """Embed distinct `utterances`, choose the threshold against `DISTRACTORS`, fit the intent classifier."""
    embeddings = encoder.encode(list(utterances))
    threshold, selection = choose_threshold(embeddings, intents, encoder.encode(list(DISTRACTORS)))
    return ExemplarIndex(tuple(utterances), tuple(intents), embeddings, threshold, selection)
