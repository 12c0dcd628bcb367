"""The geometry of a simulated user's choices: which z, how much progress, which correction.

All comparisons happen in a *weighted twist space*: a twist (vx, vy, vz in m/s; wx, wy, wz in
rad/s, base frame) is scaled by W = diag(1, 1, 1, c, c, c) with c = `angular_weight_m_per_rad`, so
1 rad/s of rotation counts as much as c m/s of translation. The default c = 0.3 m/rad is the
lever arm of the hand plus a held object (a banana's tip or a cup's rim sits 0.1-0.3 m from the
wrist axis), so an orientation error counts like the displacement it causes where collisions
happen. With c = 0.1 m/rad the oracle, driving end-effector modes, lowered the banana into the
basket with a few degrees of yaw error left (the z motion always looked like more progress) and
the hand struck the basket wall; with 0.3 it aligns first. The same c serves every method.

Joystick choice
    Given the controller's basis B (2, 6) (twist = B^T z) and the wanted twist w, the user picks
        z* = argmin_{z in [-1, 1]^2} || W (B^T z - w) ||^2,
    a convex quadratic over a box, solved exactly: the unconstrained minimiser if it lies in the
    box, otherwise the best of the four edges (each a clipped 1-D least squares).

Progress
    progress(a, w) = <W a, W w> / ||W w||^2, the fraction of the wanted motion that the achievable
    motion a = B^T z* delivers along the wanted direction (1 = all of it, <= 0 = none or backwards).

Missing direction
    The residual r = w - a is what the control space cannot deliver; the correction to ask for is
    the candidate direction d maximising <W r, W d> / ||W d|| (the largest component of r).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

DEFAULT_ANGULAR_WEIGHT_M_PER_RAD = 0.3
_EPS = 1e-12


def twist_weights(angular_weight_m_per_rad: float = DEFAULT_ANGULAR_WEIGHT_M_PER_RAD) -> np.ndarray:
    """The diagonal of W, shape (6,)."""
    return np.array([1.0, 1.0, 1.0] + [angular_weight_m_per_rad] * 3)


def best_joystick(basis_twist_base: np.ndarray, want_twist_base: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """z* in [-1, 1]^2 whose twist B^T z best reproduces `want_twist_base` (see module docstring)."""
    a = (np.asarray(basis_twist_base, dtype=float) * weights).T  # (6, k): column i = W B_i
    b = np.asarray(want_twist_base, dtype=float) * weights
    gram, target = a.T @ a, a.T @ b
    k = gram.shape[0]

    def objective(z: np.ndarray) -> float:
        return float(z @ gram @ z - 2.0 * target @ z)

    if np.linalg.cond(gram) < 1e8:
        z_free = np.linalg.solve(gram, target)
        if np.all(np.abs(z_free) <= 1.0):
            return z_free
    candidates = [np.zeros(k), np.clip(np.linalg.lstsq(a, b, rcond=None)[0], -1.0, 1.0)]
    for fixed in range(k):
        for value in (-1.0, 1.0):
            z = np.zeros(k)
            z[fixed] = value
            others = [i for i in range(k) if i != fixed]
            for free in others:  # k = 2: exactly one free coordinate on each edge
                if gram[free, free] > _EPS:
                    rest = target[free] - gram[free, fixed] * value
                    z[free] = np.clip(rest / gram[free, free], -1.0, 1.0)
            candidates.append(z)
    return min(candidates, key=objective)


def progress(achieved_twist_base: np.ndarray, want_twist_base: np.ndarray, weights: np.ndarray) -> float:
    """<W a, W w> / ||W w||^2 (module docstring); 1.0 when nothing is wanted."""
    w = np.asarray(want_twist_base, dtype=float) * weights
    norm_squared = float(w @ w)
    if norm_squared < _EPS:
        return 1.0
    return float((np.asarray(achieved_twist_base, dtype=float) * weights) @ w / norm_squared)


def weighted_norm(twist_base: np.ndarray, weights: np.ndarray) -> float:
    """||W t||: the size of a twist in the weighted space (m/s)."""
    return float(np.linalg.norm(np.asarray(twist_base, dtype=float) * weights))


def missing_direction(residual_twist_base: np.ndarray, candidates: Mapping[str, np.ndarray], weights: np.ndarray) -> tuple[str, float]:
    """(name, score) of the candidate direction with the largest weighted component of the residual.

    score = <W r, W d> / ||W d|| in m/s; candidates with zero weighted norm are skipped.
    """
    r = np.asarray(residual_twist_base, dtype=float) * weights
    best_name, best_score = "", -np.inf
    for name, direction in candidates.items():
        d = np.asarray(direction, dtype=float) * weights
        norm = float(np.linalg.norm(d))
        if norm < _EPS:
            continue
        score = float(r @ d) / norm
        if score > best_score:
            best_name, best_score = name, score
    return best_name, best_score


def direction_alignment(want_twist_base: np.ndarray, direction_twist_base: np.ndarray, weights: np.ndarray) -> float:
    """Cosine between the wanted twist and a direction in the weighted space (0 if either is zero)."""
    w = np.asarray(want_twist_base, dtype=float) * weights
    d = np.asarray(direction_twist_base, dtype=float) * weights
    denominator = float(np.linalg.norm(w) * np.linalg.norm(d))
    return float(w @ d) / denominator if denominator > _EPS else 0.0
