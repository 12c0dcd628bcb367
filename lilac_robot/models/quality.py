# Exercised by tests/test_train.py, tests/test_train_curves.py
"""Held-out quality of a latent-action model (and of an imitation policy).

For held-out steps i with normalised state s_i, language l_i, gate value alpha_i, normalised action
a_i, predicted orthonormal basis B_i (n x d) and reconstruction a_hat_i:

* reconstruction_mse = mean_i mean_j (a_hat_ij - a_ij)^2 (normalised action units), also in raw
  units (`reconstruction_mse_raw`, per dimension of the action space: m, rad per control step).
* controllability = mean_i ||B_i a_i|| / ||a_i|| over actions with ||a_i|| > 1e-6: the fraction of
  each demonstrated motion the 2-D joystick can produce in that state at all (1 = the action lies
  in the span of the bases).
* consistency (Losey et al. 2021: the same input in nearby states gives similar motion): pair
  each held-out step with its nearest other held-out state under the same utterance; for random
  unit z, mean cos(B_i^T z, B_j^T z). Reported with the mean pair distance (normalised units).
* scaling (Losey et al. 2021: a larger input gives a larger motion): for random unit directions u
  and c in (0.25, 0.5, 1), the fraction of (state, u) whose ||scale * B^T (c u)|| strictly
  increases with c. A linear decoder with full-rank bases satisfies this by construction; the
  figure guards against degenerate (zero or collapsed) bases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lilac_robot.models.networks import ImitationPolicy, LatentActionModel
from lilac_robot.models.normalization import Normalization
from lilac_robot.models.samples import Samples
from lilac_robot.world.arm import gripper_closed

SCALING_LEVELS = (0.25, 0.5, 1.0)


@dataclass(frozen=True)
class StepTensors:
    """The normalised states, scaled actions and 0/1 gripper labels of some steps (float32)."""

    states: torch.Tensor
    actions: torch.Tensor
    gripper: torch.Tensor


def step_tensors(samples: Samples, normalization: Normalization, steps: np.ndarray) -> StepTensors:
    """`StepTensors` of `samples` at the step indices `steps`."""
    return StepTensors(
        torch.as_tensor(normalization.states(samples.states[steps]), dtype=torch.float32),
        torch.as_tensor(normalization.actions(samples.actions[steps]), dtype=torch.float32),
        torch.as_tensor(gripper_closed(samples.gripper[steps]), dtype=torch.float32),
    )


@dataclass(frozen=True)
class HeldOut:
    """Normalised held-out tensors (float32) and the action scale for raw units."""

    states: torch.Tensor  # (N, D)
    language: torch.Tensor  # (N, L)
    alpha: torch.Tensor  # (N,)
    actions: torch.Tensor  # (N, d)
    utterance_rows: np.ndarray  # (N,) which utterance each step was paired with
    action_scale: np.ndarray  # (d,)
    gripper: torch.Tensor | None = None  # (N,) 0/1 commanded


def latent_quality(model: LatentActionModel, held_out: HeldOut, seed: int = 0) -> dict[str, float]:
    """The four figures of the module docstring for a latent-action model."""
    with torch.no_grad():
        reconstruction, _ = model(held_out.states, held_out.language, held_out.alpha, held_out.actions)
        bases = model.bases(held_out.states, held_out.language, held_out.alpha)
    bases_np = bases.numpy().astype(np.float64)
    actions = held_out.actions.numpy().astype(np.float64)
    error = reconstruction.numpy().astype(np.float64) - actions
    norms = np.linalg.norm(actions, axis=1)
    moving = norms > 1e-6
    captured = np.linalg.norm(np.einsum("ind,id->in", bases_np[moving], actions[moving]), axis=1) / norms[moving]
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(len(actions), bases_np.shape[1]))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return {
        "reconstruction_mse": float(np.mean(error**2)),
        "reconstruction_mse_raw": float(np.mean((error * held_out.action_scale) ** 2)),
        "controllability": float(captured.mean()) if captured.size else float("nan"),
        **_consistency(bases_np, held_out.states.numpy().astype(np.float64), held_out.utterance_rows, directions),
        "scaling": _scaling(bases_np, directions, held_out.action_scale),
        "held_out_steps": int(len(actions)),
    }


def _consistency(bases: np.ndarray, states: np.ndarray, rows: np.ndarray, directions: np.ndarray) -> dict[str, float]:
    cosines, distances = [], []
    for row in np.unique(rows):
        members = np.flatnonzero(rows == row)
        if len(members) < 2:
            continue
        points = states[members]
        squared = np.sum(points**2, axis=1)
        gaps = np.sqrt(np.maximum(squared[:, None] + squared[None, :] - 2.0 * points @ points.T, 0.0))
        np.fill_diagonal(gaps, np.inf)
        partners = members[np.argmin(gaps, axis=1)]
        motion_self = np.einsum("ind,in->id", bases[members], directions[members])
        motion_partner = np.einsum("ind,in->id", bases[partners], directions[members])
        denominator = np.linalg.norm(motion_self, axis=1) * np.linalg.norm(motion_partner, axis=1)
        cosines.extend(np.sum(motion_self * motion_partner, axis=1) / np.maximum(denominator, 1e-12))
        distances.extend(np.min(gaps, axis=1))
    if not cosines:
        return {"consistency": float("nan"), "consistency_pair_distance": float("nan")}
    return {"consistency": float(np.mean(cosines)), "consistency_pair_distance": float(np.mean(distances))}


def _scaling(bases: np.ndarray, directions: np.ndarray, action_scale: np.ndarray) -> float:
    magnitudes = np.stack(
        [np.linalg.norm(np.einsum("ind,in->id", bases, level * directions) * action_scale, axis=1) for level in SCALING_LEVELS], axis=1
    )
    return float(np.mean(np.all(np.diff(magnitudes, axis=1) > 0, axis=1)))


def imitation_quality(model: ImitationPolicy, held_out: HeldOut) -> dict[str, float]:
    """Action MSE (normalised and raw) and gripper accuracy of an imitation policy."""
    with torch.no_grad():
        predicted, gripper_logit, _ = model(held_out.states, held_out.language, held_out.alpha)
    error = predicted.numpy().astype(np.float64) - held_out.actions.numpy().astype(np.float64)
    result = {
        "reconstruction_mse": float(np.mean(error**2)),
        "reconstruction_mse_raw": float(np.mean((error * held_out.action_scale) ** 2)),
        "held_out_steps": int(len(error)),
    }
    if held_out.gripper is not None:
        result["gripper_accuracy"] = float(((gripper_logit > 0).float() == (held_out.gripper > 0.5).float()).float().mean())
    return result
