"""Analytic forward kinematics of the Franka Panda / FR3 arm (both share these kinematics).

Franka publishes the arm's kinematics as *modified* (Craig) Denavit-Hartenberg parameters. Link
i's frame follows link i-1's frame by

    T_{i-1,i} = RotX(alpha_{i-1}) · TransX(a_{i-1}) · RotZ(theta_i) · TransZ(d_i),

with theta_i = q_i for the seven revolute joints. The flange adds a fixed d = 0.107 m along
joint 7's axis. The Franka Hand sits on the flange rotated by -pi/4 about the flange z axis, and
its tool centre point (TCP: midway between the fingertips) lies 0.1034 m further along that axis:

    T_base_flange = T_01 · T_12 · ... · T_67 · TransZ(0.107)
    T_base_tcp    = T_base_flange · RotZ(-pi/4) · TransZ(0.1034)

Lengths are metres, angles radians. Every function accepts joint arrays of shape (..., 7) (one
configuration, a trajectory (T, 7), or any batch) and returns matching leading dimensions.
Quaternions are (w, x, y, z) with w >= 0.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from lilac_robot.robot.base import ARM_DOF
from lilac_robot.world import rotations
from lilac_robot.world.arm import TCP_OFFSET_M

# Modified DH rows (a_{i-1} m, d_i m, alpha_{i-1} rad) of joints 1..7, then the flange.
DH_A_M: Final[np.ndarray] = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0])
DH_D_M: Final[np.ndarray] = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107])
DH_ALPHA_RAD: Final[np.ndarray] = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0.0])

HAND_YAW_ON_FLANGE_RAD: Final[float] = -np.pi / 4
"""Rotation of the Franka Hand about the flange z axis."""

JOINT_LOWER_LIMITS_RAD: Final[np.ndarray] = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
JOINT_UPPER_LIMITS_RAD: Final[np.ndarray] = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
"""FR3 joint position limits (rad), as published by Franka (and in franky-sim's MJCF)."""
JOINT_SPEED_LIMITS_RAD_S: Final[np.ndarray] = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
"""FR3 maximum joint velocities (Franka's datasheet), rad/s."""


def _modified_dh_transforms(theta: np.ndarray, a: np.ndarray, d: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Homogeneous transforms (..., n, 4, 4) of modified DH rows; `theta` is (..., n), the rest (n,)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    transforms = np.zeros(theta.shape + (4, 4))
    transforms[..., 0, 0] = ct
    transforms[..., 0, 1] = -st
    transforms[..., 0, 3] = a
    transforms[..., 1, 0] = st * ca
    transforms[..., 1, 1] = ct * ca
    transforms[..., 1, 2] = -sa
    transforms[..., 1, 3] = -d * sa
    transforms[..., 2, 0] = st * sa
    transforms[..., 2, 1] = ct * sa
    transforms[..., 2, 2] = ca
    transforms[..., 2, 3] = d * ca
    transforms[..., 3, 3] = 1.0
    return transforms


def _as_joint_array(joint_positions: np.ndarray) -> np.ndarray:
    q = np.asarray(joint_positions, dtype=float)
    if q.shape[-1:] != (ARM_DOF,):
        raise ValueError(f"joint positions must have shape (..., {ARM_DOF}), got {q.shape}")
    return q


def link_transforms(joint_positions: np.ndarray) -> np.ndarray:
    """T_base_link_i (..., 8, 4, 4) for joint positions (..., 7) in rad: links 1..7 (index i - 1),
    then the flange (index 7). Link i's frame is its modified-DH frame, which is also the FR3 MJCF's
    `fr3_link<i>` body frame."""
    q = _as_joint_array(joint_positions)
    theta = np.concatenate([q, np.zeros(q.shape[:-1] + (1,))], axis=-1)
    links = _modified_dh_transforms(theta, DH_A_M, DH_D_M, DH_ALPHA_RAD)
    for i in range(1, links.shape[-3]):
        links[..., i, :, :] = links[..., i - 1, :, :] @ links[..., i, :, :]
    return links


def flange_transform(joint_positions: np.ndarray) -> np.ndarray:
    """T_base_flange (..., 4, 4) for joint positions (..., 7) in rad."""
    return link_transforms(joint_positions)[..., -1, :, :]


def _flange_to_tcp() -> np.ndarray:
    c, s = np.cos(HAND_YAW_ON_FLANGE_RAD), np.sin(HAND_YAW_ON_FLANGE_RAD)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, TCP_OFFSET_M], [0, 0, 0, 1]])


FLANGE_TO_TCP: Final[np.ndarray] = _flange_to_tcp()
"""T_flange_tcp: RotZ(-pi/4) · TransZ(0.1034 m)."""


def tcp_transform(joint_positions: np.ndarray) -> np.ndarray:
    """T_base_tcp (..., 4, 4) for joint positions (..., 7) in rad."""
    return flange_transform(joint_positions) @ FLANGE_TO_TCP


def _pose_from_transform(transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return transform[..., :3, 3].copy(), rotations.quat_from_matrix(transform[..., :3, :3])


def flange_pose(joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange position (..., 3) m and orientation (..., 4) (w, x, y, z) in the base frame."""
    return _pose_from_transform(flange_transform(joint_positions))


def tcp_pose(joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TCP (between the fingertips) position (..., 3) m and orientation (..., 4) (w, x, y, z), base frame."""
    return _pose_from_transform(tcp_transform(joint_positions))


def tcp_jacobian(joint_positions: np.ndarray) -> np.ndarray:
    """Geometric Jacobian J(q) (..., 6, 7) of the TCP in the base frame: [v; w] = J(q) q_dot.

    Joint i turns about z_i, the z axis of link i's modified-DH frame, through that frame's origin
    o_i, so column i is [z_i x (p_tcp - o_i); z_i] (m/rad and 1 for v in m/s, w in rad/s).
    """
    links = link_transforms(joint_positions)
    tcp = links[..., -1, :, :] @ FLANGE_TO_TCP
    axes = links[..., :ARM_DOF, :3, 2]
    origins = links[..., :ARM_DOF, :3, 3]
    linear = np.cross(axes, tcp[..., None, :3, 3] - origins)
    return np.concatenate([linear, axes], axis=-1).swapaxes(-1, -2)


def twist_view(joint_positions: np.ndarray, joint_basis: np.ndarray) -> np.ndarray:
    """J(q) B^T (..., 6, k): the TCP twist (m/s, rad/s, base frame) each of a joint-space control
    space's k axes produces at q, for joint velocities q_dot = B^T z with basis B (k, 7), so the
    twist is J(q) B^T z. For users and displays: what a joystick axis does to the hand right now."""
    basis = np.asarray(joint_basis, dtype=float)
    if basis.ndim != 2 or basis.shape[1] != ARM_DOF:
        raise ValueError(f"a joint-space basis must have shape (k, {ARM_DOF}), got {basis.shape}")
    return tcp_jacobian(joint_positions) @ basis.T
