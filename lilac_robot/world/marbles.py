# Exercised by tests/test_world_tasks.py
"""The marbles settled in the cup, simulated once per process and shared by every episode's set-up."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Final

import mujoco
import numpy as np

from lilac_robot.world import objects
from lilac_robot.world.scene_build import PHYSICS_DT_S, TABLE_CENTRE_X_M, add_table, set_physics_options

MARBLE_SETTLE_LIMIT_S: Final[float] = 10.0


@dataclass(frozen=True)
class CupContents:
    """The cup at rest on the table with the marbles settled inside it (cup yaw 0).

    Attributes:
        cup_z: height of the cup's origin (its bottom) above the table top, m (contact sinks it
            a fraction of a millimetre).
        cup_quat: the cup's resting orientation (w, x, y, z).
        marble_offsets: (NUM_MARBLES, 3) marble centres relative to the cup's origin, m.
    """

    cup_z: float
    cup_quat: np.ndarray
    marble_offsets: np.ndarray


@functools.lru_cache(maxsize=1)
def settled_cup_contents() -> CupContents:
    """Where the marbles come to rest in the cup: simulated once per process, shared by every seed.

    A model holding only the table, the cup and the marbles (the scene's own geoms, contact
    parameters and physics options) starts with the marbles in jittered layers of four inside the
    cup and steps until MuJoCo puts the cup's island to sleep (at most
    `MARBLE_SETTLE_LIMIT_S`). Starting every episode from this rest state, rather than from the
    stacked layers, spares each episode the ~5 s the marbles need to settle; since the cup always
    stands upright with yaw 0 on the flat table top, the state is the same wherever the cup stands.
    """
    spec = mujoco.MjSpec()
    set_physics_options(spec)
    add_table(spec)
    objects.add_cup(spec)
    objects.add_marbles(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    cup_adr = model.joint("cup_free").qposadr[0]
    cup_xy = np.array([TABLE_CENTRE_X_M, 0.0])
    data.qpos[cup_adr : cup_adr + 3] = [cup_xy[0], cup_xy[1], 0.0]
    marble_adr = [model.joint(objects.marble_joint_name(i, "x")).qposadr[0] for i in range(objects.NUM_MARBLES)]
    for adr, position in zip(marble_adr, _stacked_marble_positions(cup_xy)):
        data.qpos[adr : adr + 3] = position
    cup_tree = model.body_treeid[model.body("cup").id]
    for _ in range(int(MARBLE_SETTLE_LIMIT_S / PHYSICS_DT_S)):
        mujoco.mj_step(model, data)
        if data.tree_asleep[cup_tree] >= 0:
            break
    cup_position = data.qpos[cup_adr : cup_adr + 3]
    offsets = np.array([data.qpos[adr : adr + 3] - cup_position for adr in marble_adr])
    return CupContents(float(cup_position[2]), data.qpos[cup_adr + 3 : cup_adr + 7].copy(), offsets)


def _stacked_marble_positions(cup_xy: np.ndarray) -> np.ndarray:
    """(NUM_MARBLES, 3) centres in layers of four on a square inside the cup, 1 mm apart, m.

    Each is jittered sideways by up to 2 mm (a fixed generator): exactly stacked spheres would
    balance on each other, an equilibrium no real handful of marbles finds.
    """
    r = objects.MARBLE_RADIUS_M
    spacing = 0.85 * (objects.CUP.inner_radius - r - 0.003) / math.sqrt(2.0)
    corners = spacing * np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    jitter = np.random.default_rng(0).uniform(-0.002, 0.002, (objects.NUM_MARBLES, 2))
    positions = np.empty((objects.NUM_MARBLES, 3))
    for i in range(objects.NUM_MARBLES):
        layer, corner = divmod(i, 4)
        positions[i, :2] = cup_xy + corners[corner] + jitter[i]
        positions[i, 2] = objects.CUP.bottom + r + 0.001 + layer * (2 * r + 0.001)
    return positions
