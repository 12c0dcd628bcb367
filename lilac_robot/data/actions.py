# Exercised by tests/test_dataset.py
"""Actions from recorded states: the `ee-delta` and `joint-delta` action spaces of an episode.

For states observed at control steps t = 0 .. T-1 (one control period apart):

    joint-delta_t = q_{t+1} - q_t                                   (rad)
    ee-delta_t    = [p_{t+1} - p_t,  rotvec(R_{t+1} R_t^T)]         (m, rad; base frame)

R_{t+1} R_t^T is the rotation that takes the tool's orientation at t to the one at t+1, expressed
in the base frame, so its rotation vector is the angular velocity (base frame) times the period.
The last row has no successor; it is zero (the demonstration has finished). A recording that keeps
moving past its last stored row records one more state and drops it after differencing.
"""

from __future__ import annotations

import numpy as np

from lilac_robot.world import rotations as rotation_maths


def joint_delta_actions(joint_positions: np.ndarray) -> np.ndarray:
    """(T, 7) joint-delta actions q_{t+1} - q_t (rad) for joint positions (T, 7); last row zero."""
    q = np.asarray(joint_positions, dtype=float)
    actions = np.zeros_like(q)
    actions[:-1] = np.diff(q, axis=0)
    return actions


def ee_delta_actions(ee_position_base: np.ndarray, ee_quat_base: np.ndarray) -> np.ndarray:
    """(T, 6) ee-delta actions for tool positions (T, 3) m and quaternions (T, 4) (w, x, y, z).

    Columns 0-2: position change p_{t+1} - p_t (m); columns 3-5: rotvec(R_{t+1} R_t^T) (rad);
    both in the base frame. The last row is zero.
    """
    position = np.asarray(ee_position_base, dtype=float)
    actions = np.zeros((position.shape[0], 6))
    if position.shape[0] < 2:
        return actions
    rotations = rotation_maths.batch(ee_quat_base)
    actions[:-1, :3] = np.diff(position, axis=0)
    actions[:-1, 3:] = (rotations[1:] * rotations[:-1].inv()).as_rotvec()
    return actions


def canonical_quaternions(quat_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z) normalised and sign-fixed to w >= 0 (q and -q are one rotation)."""
    quat = np.asarray(quat_wxyz, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., :1] < 0, -quat, quat)
