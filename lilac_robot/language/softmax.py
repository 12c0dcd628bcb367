# Exercised by tests/test_language_index_and_gates.py, tests/test_language_prompt_gate.py
"""Class-balanced softmax regression on sentence embeddings (shared by the learned gate and the intent classifier).

For unit embeddings x_i (dim d) with labels y_i in {0, ..., K-1}:

    p(c | x) = softmax(W^T x + b)_c
    loss(W, b) = -(1/N) sum_i w_{y_i} log p(y_i | x_i) + (l2 / 2) ||W||_F^2,   w_c = N / (K_present * N_c)

(w_c weighs every present class equally however many examples it has; b is not penalised).
Minimised with L-BFGS from zero, so the fit is deterministic; `start` warm-starts it from an
earlier solution instead (a refit after adding a few examples converges in a few iterations, and
is as deterministic for the same sequence of fits). A class with no example gets the finite logit
offset `ABSENT_CLASS_LOGIT` in b and is never predicted.
"""

from __future__ import annotations

from typing import Final

import numpy as np

# Logit of a class the training labels never contain (finite, so it survives safetensors/JSON).
ABSENT_CLASS_LOGIT: Final[float] = -1.0e4


def softmax_rows(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax of (..., K) logits, computed stably (max subtracted)."""
    shifted = logits - logits.max(axis=-1, keepdims=True)
    exp = np.exp(shifted)
    return exp / exp.sum(axis=-1, keepdims=True)


def fit_softmax_regression(
    embeddings: np.ndarray,
    labels: np.ndarray,
    num_classes: int,
    l2: float,
    max_iterations: int = 500,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(W (d, K) float32, b (K,) float32) minimising the class-balanced loss above.

    `embeddings` (N, d), `labels` (N,) ints in [0, num_classes); `start` an earlier (W, b) of the
    same shapes to start from (absent classes' offsets are taken out of its b).
    """
    from scipy.optimize import minimize

    x = np.asarray(embeddings, dtype=np.float64)
    labels = np.asarray(labels, dtype=int)
    num, dim = x.shape
    counts = np.bincount(labels, minlength=num_classes)
    present = np.flatnonzero(counts)
    onehot = np.eye(num_classes)[labels]
    sample_weight = (num / (len(present) * counts[labels]))[:, None]
    absent_offset = np.full(num_classes, ABSENT_CLASS_LOGIT)
    absent_offset[present] = 0.0

    def loss_and_grad(theta: np.ndarray) -> tuple[float, np.ndarray]:
        weights = theta[: dim * num_classes].reshape(dim, num_classes)
        logits = x @ weights + theta[dim * num_classes :] + absent_offset
        logits -= logits.max(axis=1, keepdims=True)
        log_p = logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))
        loss = -(sample_weight * onehot * log_p).sum() / num + 0.5 * l2 * (weights**2).sum()
        residual = sample_weight * (np.exp(log_p) - onehot) / num
        grad_w = x.T @ residual + l2 * weights
        return float(loss), np.concatenate([grad_w.ravel(), residual.sum(axis=0)])

    if start is None:
        theta0 = np.zeros(dim * num_classes + num_classes)
    else:
        start_weights, start_bias = (np.asarray(a, dtype=np.float64) for a in start)
        if start_weights.shape != (dim, num_classes) or start_bias.shape != (num_classes,):
            raise ValueError(
                f"a warm start needs W ({dim}, {num_classes}) and b ({num_classes},), got {start_weights.shape} and {start_bias.shape}"
            )
        theta0 = np.concatenate([start_weights.ravel(), np.where(absent_offset == 0.0, start_bias, 0.0)])
    result = minimize(loss_and_grad, theta0, jac=True, method="L-BFGS-B", options={"maxiter": max_iterations})
    weights = result.x[: dim * num_classes].reshape(dim, num_classes)
    bias = result.x[dim * num_classes :] + absent_offset
    return weights.astype(np.float32), bias.astype(np.float32)
