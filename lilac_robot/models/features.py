"""The one definition of a model's state vector.

    s = [ q (7, rad) | p_tcp (3, m) | r6(R_tcp) (6) | w_gripper (1, m) | p_obj_1 .. p_obj_N (3 each, m) ]

All positions are in the robot's base frame. The tool orientation enters as its rotation matrix's
first two columns, r6(R) = [R[:, 0], R[:, 1]] (Zhou et al. 2019): unlike a quaternion it is
continuous and unique (q and -q are the same rotation), so nearby poses give nearby states.
Objects enter in the order `object_names` (a run stores the order it was trained with; normally
`lilac_robot.world.objects.TRACKED_OBJECTS`). D = 17 + 3 N.

Signatures others call: `state_vector(observation, object_names) -> (D,)` and
`episode_states(episode, object_names=None) -> (T, D)`, float64.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lilac_robot.data.episode import Episode
from lilac_robot.robot.base import Observation

PROPRIO_DIM = 17  # 7 joints + 3 position + 6 orientation + 1 gripper


def state_dim(num_objects: int) -> int:
    """D for a scene with `num_objects` tracked objects."""
    return PROPRIO_DIM + 3 * num_objects


def rotation_6d(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 6) first two columns of their rotation matrices."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    column_0 = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
    column_1 = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], axis=-1)
    return np.concatenate([column_0, column_1], axis=-1)


def state_vector(observation: Observation, object_names: Sequence[str]) -> np.ndarray:
    """The (D,) state of one observation; KeyError naming an object the observation lacks."""
    objects = []
    for name in object_names:
        if name not in observation.object_positions_base:
            raise KeyError(f"the observation has no position for object {name!r}, which the model's state needs")
        objects.append(np.asarray(observation.object_positions_base[name], dtype=float).reshape(3))
    return np.concatenate(
        [
            np.asarray(observation.joint_positions, dtype=float).reshape(7),
            np.asarray(observation.ee_position_base, dtype=float).reshape(3),
            rotation_6d(observation.ee_quat_base),
            [float(observation.gripper_width)],
            *objects,
        ]
    )


def episode_states(episode: Episode, object_names: Sequence[str] | None = None) -> np.ndarray:
    """The (T, D) states of every step of `episode`, objects in `object_names` (default: the episode's)."""
    names = tuple(episode.object_names if object_names is None else object_names)
    missing = [n for n in names if n not in episode.object_names]
    if missing:
        raise KeyError(f"the episode tracks no object {missing[0]!r}, which the model's state needs")
    columns = [episode.object_names.index(n) for n in names]
    objects = np.asarray(episode.object_positions, dtype=float)[:, columns, :].reshape(episode.num_steps, 3 * len(names))
    return np.concatenate(
        [
            np.asarray(episode.joint_positions, dtype=float),
            np.asarray(episode.ee_position, dtype=float),
            rotation_6d(episode.ee_quat),
            np.asarray(episode.gripper_width, dtype=float).reshape(-1, 1),
            objects,
        ],
        axis=1,
    )
