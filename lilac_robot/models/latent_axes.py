"""Which latent directions an utterance's demonstrations use; a control space keeps only those.

For an exemplar utterance u and the training steps (s_t, a_t) of the episodes it describes, the
trained encoder gives z_t = tanh(Encoder(h'(s_t, u), a_t)) in [-1, 1]^2. Their second-moment
matrix M = mean_t z_t z_t^T (2 x 2) has eigenpairs (lambda_1 >= lambda_2, v_1, v_2). When

    lambda_2 < UNUSED_FRACTION * (lambda_1 + lambda_2)

the demonstrations move along one latent direction only (a pure correction is a constant-speed
motion along one direction), and the basis row combination v_2^T B was never fitted by the loss:
it holds whatever the basis head produced. In trained runs that "spare" axis carried 0.2-1.1 rad/s
of wrist roll, pitch and yaw at full deflection (the 'left' and 'forward' spaces); a person who
uses it to chase a small residual tilts the hand, and no correction in the vocabulary can level it
again (the documented cause of most `shifted` failures, docs/results.md). Such a space keeps the
demonstrated axis only:

    B' = [ v_1^T B ; 0 ]      (stick axis 1 drives the demonstrated direction, axis 2 does nothing)

Utterances whose demonstrations use both directions (instructions) keep B unchanged. The axes are
computed once after training and stored in the run as `latent_axes.json` ({exemplar: [v_1x, v_1y]
or null}); runs without the file keep every basis unchanged.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Final

import numpy as np
import torch

from lilac_robot.io import write_json_atomic
from lilac_robot.models.networks import LatentActionModel

UNUSED_FRACTION: Final[float] = 0.05
LATENT_AXES_FILE: Final[str] = "latent_axes.json"

LatentAxes = dict[str, np.ndarray | None]


def demonstrated_axis(latents: np.ndarray) -> np.ndarray | None:
    """v_1 (2,) when `latents` (T, 2) use one direction only (module docstring), else None."""
    z = np.asarray(latents, dtype=float)
    if z.shape[0] == 0:
        return None
    eigenvalues, eigenvectors = np.linalg.eigh(z.T @ z / z.shape[0])  # ascending
    total = float(eigenvalues.sum())
    if total <= 0.0 or eigenvalues[0] >= UNUSED_FRACTION * total:
        return None
    axis = eigenvectors[:, -1]
    return axis if axis[int(np.argmax(np.abs(axis)))] > 0 else -axis  # a fixed sign: the larger entry positive


def fit_latent_axes(model: LatentActionModel, states: torch.Tensor, actions: torch.Tensor, language: torch.Tensor, alphas: torch.Tensor,
                    steps_of_utterance: dict[str, np.ndarray]) -> LatentAxes:
    """{utterance: v_1 or None} from normalised states/actions (N, D)/(N, d), the utterances'
    embeddings (U, L) and alpha labels (U,) in the order of `steps_of_utterance` (utterance -> step rows)."""
    axes: LatentAxes = {}
    model.eval()
    with torch.no_grad():
        for row, (utterance, steps) in enumerate(steps_of_utterance.items()):
            index = torch.as_tensor(steps, dtype=torch.long)
            count = len(steps)
            _, z, _ = model(states[index], language[row].expand(count, -1), alphas[row].expand(count), actions[index])
            axes[utterance] = demonstrated_axis(z.numpy())
    return axes


def restrict(basis: np.ndarray, axis: np.ndarray | None) -> np.ndarray:
    """B' = [v_1^T B; 0] for a (2, d) basis, or B itself when `axis` is None."""
    if axis is None:
        return basis
    restricted = np.zeros_like(basis)
    restricted[0] = axis.astype(basis.dtype) @ basis
    return restricted


def save_latent_axes(directory: Path, axes: LatentAxes) -> None:
    """Write `latent_axes.json` atomically."""
    write_json_atomic(Path(directory) / LATENT_AXES_FILE, {u: (None if a is None else [float(x) for x in a]) for u, a in axes.items()})


def load_latent_axes(directory: Path) -> LatentAxes:
    """The run's axes ({} for runs trained before the file existed)."""
    path = Path(directory) / LATENT_AXES_FILE
    if not path.is_file():
        return {}
    return {u: (None if a is None else np.asarray(a, dtype=np.float32)) for u, a in json.loads(path.read_text(encoding="utf-8")).items()}
