# Exercised by tests/test_kinematics.py, tests/test_safety_geometry.py
"""Rotation maths on unit quaternions (w, x, y, z): the one module the package does it in.

Per-control-step helpers are thin wrappers over MuJoCo's C quaternion routines (`mju_*`): a call
costs about a microsecond, where building a `scipy.spatial.transform.Rotation` costs tens. Whole
trajectories go through scipy's batched `Rotation` (`batch`, `wxyz`), built here from (w, x, y, z)
(scipy itself orders quaternions (x, y, z, w)). `quat_from_matrix` converts batches of matrices
(Shepperd's method), `rotvec_between` is the finite-difference rotation of two observations.
Conventions: q_a * q_b applies q_b first; `rotvec(q)` is the rotation vector (axis times angle,
rad) of the shortest rotation q represents, angle in [0, pi].
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation as Rotation  # re-exported: the batch rotation type

Z_AXIS = np.array([0.0, 0.0, 1.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion product a * b (rotation b, then a)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


def inverse(q: np.ndarray) -> np.ndarray:
    """Inverse (conjugate) of a unit quaternion."""
    out = np.empty(4)
    mujoco.mju_negQuat(out, np.asarray(q, dtype=float))
    return out


def from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` rad about the unit vector `axis`: (cos(angle/2), sin(angle/2) axis)."""
    half = 0.5 * angle
    return np.concatenate([[math.cos(half)], math.sin(half) * np.asarray(axis, dtype=float)])


def about_z(angle: float) -> np.ndarray:
    """Rotation by `angle` rad about +z."""
    return np.array([math.cos(0.5 * angle), 0.0, 0.0, math.sin(0.5 * angle)])


def rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of q, rad, along the shorter way round (angle <= pi)."""
    out = np.empty(3)
    mujoco.mju_quat2Vel(out, np.asarray(q, dtype=float), 1.0)
    return out


def rotate(q: np.ndarray, vector: ArrayLike) -> np.ndarray:
    """`vector` (3,) rotated by q: R(q) v."""
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, np.asarray(vector, dtype=float), np.asarray(q, dtype=float))
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (numpy.cross costs ~10 us per call on 3-vectors, this ~1)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of q."""
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def yaw(q: np.ndarray) -> float:
    """Heading of q's x axis in the horizontal plane, atan2(R_yx, R_xx), rad."""
    w, x, y, z = q
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def batch(quat_wxyz: np.ndarray) -> Rotation:
    """scipy `Rotation` of quaternions (..., 4) given as (w, x, y, z)."""
    return Rotation.from_quat(np.asarray(quat_wxyz, dtype=float)[..., [1, 2, 3, 0]])


def wxyz(rotation: Rotation) -> np.ndarray:
    """Quaternions (..., 4) as (w, x, y, z) of a scipy `Rotation`."""
    return rotation.as_quat()[..., [3, 0, 1, 2]]


def rotvec_between(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of q_rel = q1 * conj(q0), rad, the shorter way round (zero below 1e-12).

    q_rel = (w1 w0 + v1.v0, -w1 v0 + w0 v1 - v1 x v0); with w_rel < 0 flipped to -q_rel, the
    vector is v_rel / |v_rel| * 2 atan2(|v_rel|, w_rel).
    """
    w0, v0 = q0[0], np.asarray(q0[1:])
    w1, v1 = q1[0], np.asarray(q1[1:])
    rel_w = w1 * w0 + v1 @ v0
    rel_v = -w1 * v0 + w0 * v1 - np.cross(v1, v0)
    if rel_w < 0:
        rel_w, rel_v = -rel_w, -rel_v
    sin_half = float(np.linalg.norm(rel_v))
    angle = 2.0 * np.arctan2(sin_half, rel_w)
    return rel_v / sin_half * angle if sin_half > 1e-12 else np.zeros(3)


def quat_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (w, x, y, z), w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: build the quaternion from whichever of 1 + trace, 1 + 2 R_xx - trace, ...
    is largest, so the division is always by a number >= 1/2 (numerically stable everywhere).
    """
    r = np.asarray(rotation, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    candidates = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=-1)
    best = np.argmax(candidates, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(candidates, best[..., None], axis=-1)[..., 0], 1e-300)) * 2  # = 4 |q_best|
    zy, yz = r[..., 2, 1], r[..., 1, 2]
    xz, zx = r[..., 0, 2], r[..., 2, 0]
    yx, xy = r[..., 1, 0], r[..., 0, 1]
    from_w = np.stack([s / 4, (zy - yz) / s, (xz - zx) / s, (yx - xy) / s], axis=-1)
    from_x = np.stack([(zy - yz) / s, s / 4, (xy + yx) / s, (xz + zx) / s], axis=-1)
    from_y = np.stack([(xz - zx) / s, (xy + yx) / s, s / 4, (yz + zy) / s], axis=-1)
    from_z = np.stack([(yx - xy) / s, (xz + zx) / s, (yz + zy) / s, s / 4], axis=-1)
    quat = np.choose(best[..., None], [from_w, from_x, from_y, from_z])
    quat = np.where(quat[..., :1] < 0, -quat, quat)
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)


def turn_matrix(angular_velocity: np.ndarray, period_s: float) -> np.ndarray:
    """exp([w] T) (3, 3) by Rodrigues' formula: the rotation turning at w (rad/s) makes in T seconds."""
    wx, wy, wz = angular_velocity.tolist()
    angle = math.sqrt(wx * wx + wy * wy + wz * wz) * period_s
    if angle == 0.0:
        return np.eye(3)
    unit = period_s / angle
    kx, ky, kz = wx * unit, wy * unit, wz * unit
    s, c = math.sin(angle), 1.0 - math.cos(angle)
    return np.array([
        [1.0 - c * (ky * ky + kz * kz), c * kx * ky - s * kz, c * kx * kz + s * ky],
        [c * kx * ky + s * kz, 1.0 - c * (kx * kx + kz * kz), c * ky * kz - s * kx],
        [c * kx * kz - s * ky, c * ky * kz + s * kx, 1.0 - c * (kx * kx + ky * ky)],
    ])  # fmt: skip
