# Exercised by tests/test_models_properties.py, tests/test_perturb.py
"""The one definition of a model's state vector.

    s = [ q (7, rad) | p_tcp (3, m) | r6(R_tcp) (6) | w_gripper (1, m) | p_obj_1 .. p_obj_N (3 each, m) ]

All positions are in the robot's base frame, and with `state_features="tcp-relative"` each object
enters as its offset from the TCP, d = p_obj - p_tcp (m, base frame), instead of its absolute
position; with "tcp-log" (what `lilac train` uses) as that offset compressed per axis,
sign(d) log(1 + |d| / OFFSET_LOG_SCALE_M), so the last centimetres before a grasp span as many
units as the decimetres across the table (`compress_offsets`). The offset is what the expert's
motion depends on (approach = move along the offset), and one demonstration sweeps it over a whole
range of values, whereas an absolute object position is a single value per scene (what that did
to unseen scenes: docs/results.md, "Session 1"). A run config without `state_features` reads as
`LEGACY_STATE_FEATURES` ("absolute"). The tool orientation enters as its rotation matrix's
first two columns, r6(R) = [R[:, 0], R[:, 1]] (Zhou et al. 2019): unlike a quaternion it is
continuous and unique (q and -q are the same rotation), so nearby poses give nearby states.
Objects enter in the order `object_names` (a run stores the order it was trained with; normally
`lilac_robot.world.objects.TRACKED_OBJECTS`). D = 17 + 3 N.

Signatures others call: `state_vector(observation, object_names, state_features) -> (D,)` and
`episode_states(episode, object_names=None, *, state_features) -> (T, D)`, float64; `state_features`
has no default, a caller says which (new runs `choices.DEFAULT_STATE_FEATURES`, old ones `LEGACY_STATE_FEATURES`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lilac_robot.choices import STATE_FEATURES
from lilac_robot.data.episode import Episode
from lilac_robot.robot.base import Observation

PROPRIO_DIM = 17  # 7 joints + 3 position + 6 orientation + 1 gripper
OFFSET_LOG_SCALE_M = 0.01  # tcp-log: offsets d enter as sign(d) log(1 + |d| / this), per axis
LEGACY_STATE_FEATURES = "absolute"  # what a run config without the key was trained with


def check_state_features(state_features: str) -> None:
    """ValueError unless `state_features` is one of `STATE_FEATURES`."""
    if state_features not in STATE_FEATURES:
        raise ValueError(f"unknown state features {state_features!r}; choose one of: {', '.join(STATE_FEATURES)}")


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


def _rotation_6d_one(quat_wxyz: np.ndarray) -> tuple[float, ...]:
    """`rotation_6d` of a single quaternion with scalar arithmetic (the control loop's hot path)."""
    w, x, y, z = (float(c) for c in quat_wxyz)
    norm_sq = w * w + x * x + y * y + z * z
    s = 2.0 / norm_sq  # dividing by |q|^2 normalises the quaternion inside the formula
    return (
        1 - s * (y * y + z * z),
        s * (x * y + w * z),
        s * (x * z - w * y),
        s * (x * y - w * z),
        1 - s * (x * x + z * z),
        s * (y * z + w * x),
    )


def state_vector(observation: Observation, object_names: Sequence[str], state_features: str) -> np.ndarray:
    """The (D,) state of one observation; KeyError naming an object the observation lacks."""
    check_state_features(state_features)
    state = np.empty(state_dim(len(object_names)))
    state[0:7] = observation.joint_positions
    state[7:10] = observation.ee_position_base
    state[10:16] = _rotation_6d_one(observation.ee_quat_base)
    state[16] = observation.gripper_width
    positions = observation.object_positions_base
    for i, name in enumerate(object_names):
        if name not in positions:
            raise KeyError(f"the observation has no position for object {name!r}, which the model's state needs")
        state[PROPRIO_DIM + 3 * i : PROPRIO_DIM + 3 * i + 3] = positions[name]
    if state_features != "absolute":
        state[PROPRIO_DIM:] -= np.tile(state[7:10], len(object_names))
        if state_features == "tcp-log":
            state[PROPRIO_DIM:] = compress_offsets(state[PROPRIO_DIM:])
    return state


def compress_offsets(offsets: np.ndarray) -> np.ndarray:
    """sign(d) log(1 + |d| / OFFSET_LOG_SCALE_M), elementwise: centimetres near an object and
    decimetres across the table both span a few units, so a learned space sees small offsets."""
    return np.sign(offsets) * np.log1p(np.abs(offsets) / OFFSET_LOG_SCALE_M)


def episode_states(episode: Episode, object_names: Sequence[str] | None = None, *, state_features: str) -> np.ndarray:
    """The (T, D) states of every step of `episode`, objects in `object_names` (default: the episode's)."""
    check_state_features(state_features)
    names = tuple(episode.object_names if object_names is None else object_names)
    missing = [n for n in names if n not in episode.object_names]
    if missing:
        raise KeyError(f"the episode tracks no object {missing[0]!r}, which the model's state needs")
    columns = [episode.object_names.index(n) for n in names]
    objects = np.asarray(episode.object_positions, dtype=float)[:, columns, :]
    tcp = np.asarray(episode.ee_position, dtype=float)
    if state_features != "absolute":
        objects = objects - tcp[:, None, :]
        if state_features == "tcp-log":
            objects = compress_offsets(objects)
    return np.concatenate(
        [
            np.asarray(episode.joint_positions, dtype=float),
            tcp,
            rotation_6d(episode.ee_quat),
            np.asarray(episode.gripper_width, dtype=float).reshape(-1, 1),
            objects.reshape(episode.num_steps, 3 * len(names)),
        ],
        axis=1,
    )
