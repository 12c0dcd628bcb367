# Exercised by tests/test_retrieval_directions.py
"""Which intent an utterance names: softmax regression on the exemplar embeddings.

Nearest-exemplar retrieval alone confuses opposite directions: all-MiniLM-L6-v2 puts "move to the
left" at cosine 0.88 from "move to the right", closer than to most other "left" phrasings, because
the two sentences share every word but one. Their difference is nevertheless a consistent direction
in embedding space, which a linear classifier trained on all exemplars of both intents finds:

    p(intent c | x) = softmax(W^T x + b)_c         x: unit utterance embedding (d,)

fitted class-balanced with an L2 penalty l2 / 2 ||W||^2 (`language.softmax`). l2 = 1e-4 is the
default: on the packaged training phrasings, 5-fold cross-validation (folds holding out every
intent's k-th phrasing together, so the mirrored "... left" / "... right" twin is never in training
while the other is tested) gave accuracy 0.935 / 0.947 / 0.947 for l2 = 1e-3 / 1e-4 / 1e-5, and a
weaker penalty only makes the fit slower; see docs/benchmarks.md, "Utterance retrieval".

The classifier's confidence max_c p(c | x) is reported but not thresholded: on held-out phrasings
the wrong predictions were as confident (up to 0.90) as the median correct one (0.92), so a
confidence bar would reject correct corrections without removing the wrong ones.

On disk (inside a run directory): `intent_classifier.safetensors` with W (d, K) and b (K,), and
the K intent ids, in column order, in its metadata.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Final, NamedTuple

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.io import atomic_path
from lilac_robot.language.softmax import fit_softmax_regression, softmax_rows

CLASSIFIER_FILE: Final[str] = "intent_classifier.safetensors"
DEFAULT_L2: Final[float] = 1e-4


class IntentPrediction(NamedTuple):
    """The most probable intent and its probability (the classifier's confidence, in [0, 1])."""

    intent: str
    confidence: float


@dataclass(frozen=True)
class IntentClassifier:
    """Softmax regression from a unit sentence embedding to one of `intents` (see the module docstring)."""

    intents: tuple[str, ...]  # K intent ids, column order of weights
    weights: np.ndarray  # (d, K) float32
    bias: np.ndarray  # (K,) float32

    def __post_init__(self) -> None:
        if self.weights.ndim != 2 or self.weights.shape[1] != len(self.intents) or self.bias.shape != (len(self.intents),):
            raise ValueError(
                f"an intent classifier over {len(self.intents)} intents needs weights (d, {len(self.intents)}) and bias ({len(self.intents)},)"
            )

    def probabilities(self, embedding: np.ndarray) -> np.ndarray:
        """p(intent = intents[c] | embedding), shape (K,)."""
        return softmax_rows(np.asarray(embedding, dtype=np.float32) @ self.weights + self.bias)

    def predict(self, embedding: np.ndarray) -> IntentPrediction:
        """argmax_c p(c | embedding) and that probability."""
        probabilities = self.probabilities(embedding)
        best = int(np.argmax(probabilities))
        return IntentPrediction(self.intents[best], float(probabilities[best]))

    @classmethod
    def fit(
        cls, embeddings: np.ndarray, intents: tuple[str, ...], l2: float = DEFAULT_L2, start: IntentClassifier | None = None
    ) -> IntentClassifier:
        """Fit on (N, d) unit exemplar embeddings and their N intent ids (at least one); `start`, a
        classifier over the same intents, warm-starts the fit (a refit after teaching a phrase)."""
        classes = tuple(sorted(set(intents)))
        if not classes:
            raise ValueError("an intent classifier needs at least one labelled exemplar")
        if start is not None and start.intents != classes:
            raise ValueError(f"a warm start needs a classifier over the intents {classes}, got {start.intents}")
        labels = np.array([classes.index(i) for i in intents], dtype=int)
        weights, bias = fit_softmax_regression(
            embeddings, labels, len(classes), l2, start=None if start is None else (start.weights, start.bias)
        )
        return cls(classes, weights, bias)

    def save(self, directory: Path) -> None:
        """Write `intent_classifier.safetensors` into `directory` atomically."""
        from safetensors.numpy import save

        payload = save({"weights": self.weights, "bias": self.bias}, metadata={"intents": json.dumps(list(self.intents))})
        with atomic_path(Path(directory) / CLASSIFIER_FILE) as tmp:
            tmp.write_bytes(payload)

    @classmethod
    def load(cls, directory: Path) -> IntentClassifier:
        """Read `intent_classifier.safetensors`; one sentence if it is malformed."""
        from safetensors import SafetensorError, safe_open

        path = Path(directory) / CLASSIFIER_FILE
        try:
            with safe_open(str(path), framework="numpy") as handle:
                intents = tuple(json.loads((handle.metadata() or {})["intents"]))
                return cls(intents, handle.get_tensor("weights"), handle.get_tensor("bias"))
        except (OSError, KeyError, ValueError, TypeError, SafetensorError) as error:
            raise UserInputError(f"the intent classifier {path} is damaged ({error}); retrain the run") from None
