"""Small rotation helpers on unit quaternions (w, x, y, z), for per-control-step code.

Thin wrappers over MuJoCo's C quaternion routines (`mju_*`): a call costs about a microsecond,
where building a `scipy.spatial.transform.Rotation` costs tens. Conventions: q_a * q_b applies
q_b first; `rotvec(q)` is the rotation vector (axis times angle, rad) of the shortest rotation q
represents, angle in [0, pi].
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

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


def rotate(q: np.ndarray, vector: np.ndarray) -> np.ndarray:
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
