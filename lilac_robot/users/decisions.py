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

import math
from collections.abc import Mapping

import numpy as np

DEFAULT_ANGULAR_WEIGHT_M_PER_RAD = 0.3
_EPS = 1e-12
_MAX_CONDITION = 1e8


def twist_weights(angular_weight_m_per_rad: float = DEFAULT_ANGULAR_WEIGHT_M_PER_RAD) -> np.ndarray:
    """The diagonal of W, shape (6,)."""
    return np.array([1.0, 1.0, 1.0] + [angular_weight_m_per_rad] * 3)


def best_joystick(basis_twist_base: np.ndarray, want_twist_base: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """z* in [-1, 1]^2 whose twist B^T z best reproduces `want_twist_base` (see module docstring).

    With G = A^T A and t = A^T W w (A = W B^T, 6 x 2) the objective is z^T G z - 2 t^T z. G is a
    2 x 2 symmetric PSD matrix, so everything is closed form (this runs several times per
    simulated step): the free minimiser G^-1 t when cond(G) < 1e8 and it lies in the box; else the
    best of z = 0, the clipped minimum-norm minimiser G^+ t (= G^-1 t when well conditioned), and
    the four edges (each a clipped 1-D least squares).
    """
    basis = np.asarray(basis_twist_base, dtype=float)
    if basis.shape[0] != 2:
        raise ValueError(f"a joystick drives a 2-D control space, got a basis of shape {basis.shape}")
    a = basis * weights  # rows: W B_0, W B_1
    b = np.asarray(want_twist_base, dtype=float) * weights
    g00, g01, g11 = float(a[0] @ a[0]), float(a[0] @ a[1]), float(a[1] @ a[1])
    t0, t1 = float(a[0] @ b), float(a[1] @ b)
    trace, det = g00 + g11, g00 * g11 - g01 * g01
    largest = 0.5 * trace + math.sqrt(max(0.25 * trace * trace - det, 0.0))
    if largest > 0.0 and det / largest * _MAX_CONDITION > largest:  # smallest eigenvalue = det / largest
        free = ((g11 * t0 - g01 * t1) / det, (g00 * t1 - g01 * t0) / det)
        if abs(free[0]) <= 1.0 and abs(free[1]) <= 1.0:
            return np.array(free)
    elif trace > _EPS:
        free = tuple(np.linalg.pinv(np.array([[g00, g01], [g01, g11]])) @ np.array([t0, t1]))
    else:
        return np.zeros(2)  # no control space: nothing moves

    def objective(z: tuple[float, float]) -> float:
        return g00 * z[0] * z[0] + 2.0 * g01 * z[0] * z[1] + g11 * z[1] * z[1] - 2.0 * (t0 * z[0] + t1 * z[1])

    candidates = [(0.0, 0.0), (_clip_unit(free[0]), _clip_unit(free[1]))]
    for value in (-1.0, 1.0):  # edges z0 = +-1 (z1 free), then z1 = +-1 (z0 free)
        candidates.append((value, _clip_unit((t1 - g01 * value) / g11) if g11 > _EPS else 0.0))
        candidates.append((_clip_unit((t0 - g01 * value) / g00) if g00 > _EPS else 0.0, value))
    return np.array(min(candidates, key=objective))


def _clip_unit(value: float) -> float:
    return min(1.0, max(-1.0, value))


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
