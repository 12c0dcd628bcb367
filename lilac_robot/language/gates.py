# Exercised by tests/test_language_index_and_gates.py, tests/test_language_prompt_gate.py
"""Alpha gates: how much scene context an utterance needs (1 instruction, 0.5 in-between, 0 correction).

All gates share one interface, `AlphaGate.alpha(utterance, embedding, exemplar) -> float` with
the value in `ALPHA_VALUES`, and are chosen by name:

* `learned` (default): multinomial logistic regression on the utterance's sentence embedding x
  (unit vector, dim d), trained on the dataset's alpha labels:
      p(c | x) = softmax(W^T x + b)_c,  c in {0, 0.5, 1},
  fitted by minimising the class-balanced cross-entropy + (l2 / 2) ||W||^2 with L-BFGS
  (deterministic; `language.softmax`). Classes absent from the labels are never predicted. Output: argmax_c p(c | x).
* `table`: a JSON object utterance -> alpha (what the public LILAC code shipped), looked up by
  the retrieved exemplar (then by the raw utterance); a miss falls back to `learned` and is logged.
* `prompt`: the paper's few-shot language-model prompt; see `lilac_robot.language.prompt_gate`.

On disk (inside a run directory): `gate.json` (the default gate's name and settings) and
`gate_learned.safetensors` (W (d, 3), b (3,)).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Protocol, runtime_checkable

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.intents import ALPHA_VALUES
from lilac_robot.io import atomic_path
from lilac_robot.language.softmax import fit_softmax_regression, softmax_rows

LEARNED_WEIGHTS_FILE: Final[str] = "gate_learned.safetensors"
GATE_CONFIG_FILE: Final[str] = "gate.json"

log = logging.getLogger(__name__)


@runtime_checkable
class AlphaGate(Protocol):
    """Maps an utterance (text, unit embedding, retrieved exemplar) to alpha in {0, 0.5, 1}."""

    @property
    def name(self) -> str:
        """The gate's name in parses and logs ("learned", "prompt", "table")."""
        ...

    def alpha(self, utterance: str, embedding: np.ndarray, exemplar: str) -> float:
        """The gate value for this utterance."""
        ...


@dataclass(frozen=True)
class LearnedGate:
    """Softmax regression on sentence embeddings (see the module docstring)."""

    weights: np.ndarray  # (dim, 3) float32
    bias: np.ndarray  # (3,) float32
    name: str = "learned"

    def probabilities(self, embedding: np.ndarray) -> np.ndarray:
        """p(alpha = ALPHA_VALUES[c] | embedding), shape (3,)."""
        return softmax_rows(np.asarray(embedding, dtype=np.float32) @ self.weights + self.bias)

    def alpha(self, utterance: str, embedding: np.ndarray, exemplar: str) -> float:
        """argmax_c p(c | embedding) as an alpha value."""
        logits = np.asarray(embedding, dtype=np.float32) @ self.weights + self.bias
        return ALPHA_VALUES[int(np.argmax(logits))]

    @classmethod
    def fit(cls, embeddings: np.ndarray, alphas: np.ndarray, l2: float = 1e-2) -> LearnedGate:
        """Fit W, b on (N, dim) unit embeddings and their (N,) alpha labels in {0, 0.5, 1}."""
        labels = np.array([ALPHA_VALUES.index(float(a)) for a in alphas], dtype=int)
        return cls(*fit_softmax_regression(embeddings, labels, len(ALPHA_VALUES), l2))

    def save(self, directory: Path) -> None:
        """Write `gate_learned.safetensors` into `directory` atomically."""
        from safetensors.numpy import save

        with atomic_path(Path(directory) / LEARNED_WEIGHTS_FILE) as tmp:
            tmp.write_bytes(save({"weights": self.weights, "bias": self.bias}))

    @classmethod
    def load(cls, directory: Path) -> LearnedGate:
        """Read `gate_learned.safetensors`; one sentence if it is missing or malformed."""
        from safetensors.numpy import load_file

        path = Path(directory) / LEARNED_WEIGHTS_FILE
        try:
            tensors = load_file(str(path))
            weights, bias = tensors["weights"], tensors["bias"]
        except (OSError, KeyError, ValueError, RuntimeError) as error:
            raise UserInputError(f"the learned gate {path} is missing or damaged ({error}); retrain the run") from None
        if weights.ndim != 2 or weights.shape[1] != len(ALPHA_VALUES) or bias.shape != (len(ALPHA_VALUES),):
            raise UserInputError(
                f"the learned gate {path} has weights {weights.shape} and bias {bias.shape}, expected (dim, 3) and (3,); retrain the run"
            )
        return cls(weights, bias)


def read_alpha_table(path: Path) -> dict[str, float]:
    """A JSON object utterance -> alpha in {0, 0.5, 1}; one sentence on anything else."""
    try:
        table = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserInputError(
            f"cannot read the alpha table {path} ({error}); give a JSON object mapping utterances to 0, 0.5 or 1"
        ) from None
    if not isinstance(table, dict):
        raise UserInputError(f"the alpha table {path} is not a JSON object; give an object mapping utterances to 0, 0.5 or 1")
    bad = [k for k, v in table.items() if not isinstance(v, (int, float)) or float(v) not in ALPHA_VALUES]
    if bad:
        raise UserInputError(f"the alpha table {path} maps {bad[0]!r} to {table[bad[0]]!r}; every value must be 0, 0.5 or 1")
    return {str(k): float(v) for k, v in table.items()}


@dataclass(frozen=True)
class TableGate:
    """alpha from a fixed utterance -> alpha table, keyed by the retrieved exemplar."""

    table: dict[str, float]
    fallback: AlphaGate
    name: str = "table"

    def alpha(self, utterance: str, embedding: np.ndarray, exemplar: str) -> float:
        """table[exemplar], else table[utterance], else the fallback gate (logged)."""
        for key in (exemplar, utterance):
            if key in self.table:
                return self.table[key]
        log.warning("alpha table has no entry for exemplar %r; using the %s gate", exemplar, self.fallback.name)
        return self.fallback.alpha(utterance, embedding, exemplar)
