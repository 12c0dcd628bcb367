# Exercised by tests/test_generate.py
"""Correction motions: the tool twist a correction asks for, step by step, from a given state.

Pure corrections (alpha 0) need no scene context: the twist is a constant speed along the
correction's direction in the user's frame, `intents.correction_twist_base(intent)`:

    twist_base = s * d_base        s ~ U(LINEAR_SPEED_M_S) m/s, or U(ANGULAR_SPEED_RAD_S) rad/s for twists

The two in-between corrections (alpha 0.5) depend on the scene, and start only while the hand
holds the object they name:

- `lower-bowl`: move the held bowl straight down at s m/s, slowing so its bottom stops
  `BOWL_CLEARANCE_M` above the highest surface under it (table top z = 0, the tray's top if the
  bowl is over the tray, the pedestal's top if over the pedestal): v_z = -min(s, gap / T) for the
  control period T and gap = bottom height - surface - clearance;
- `tilt-cup`: turn the held cup at s rad/s about the horizontal axis k = e_z x d, where d is the
  horizontal unit direction from the cup to its pouring target (bowl or mug), so the cup's opening
  tips towards the target, until it is `MAX_CUP_TILT_RAD` from upright.

All twists are (vx, vy, vz, wx, wy, wz) in m/s and rad/s, base frame, about the TCP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from lilac_robot.intents import CORRECTION_IDS, correction_twist_base
from lilac_robot.robot.base import Observation
from lilac_robot.world import objects, rotations
from lilac_robot.world.tasks import TASK_SPECS

LINEAR_SPEED_M_S: Final[tuple[float, float]] = (0.04, 0.08)
ANGULAR_SPEED_RAD_S: Final[tuple[float, float]] = (0.3, 0.6)
DURATION_S: Final[tuple[float, float]] = (1.0, 2.0)
BOWL_CLEARANCE_M: Final[float] = 0.02
MIN_BOWL_DROP_M: Final[float] = 0.04
MAX_CUP_TILT_RAD: Final[float] = math.radians(110.0)
HELD_OBJECT: Final[dict[str, str]] = {"lower-bowl": "bowl", "tilt-cup": "cup"}


def _up_axis(quat_wxyz: np.ndarray) -> np.ndarray:
    """The body z axis (its 'up' when upright) of an orientation (w, x, y, z), base frame."""
    q = np.asarray(quat_wxyz, dtype=float)
    return rotations.batch(q).apply([0.0, 0.0, 1.0])


def tilt_from_upright_rad(quat_wxyz: np.ndarray) -> float:
    """Angle (rad) between an object's up axis and base +z."""
    return float(np.arccos(np.clip(_up_axis(quat_wxyz)[2], -1.0, 1.0)))


def support_height_m(observation: Observation, xy: np.ndarray) -> float:
    """Height (m, base frame) of the highest surface under the point `xy`: table, tray or pedestal."""
    heights = [0.0]
    tray_position = observation.object_positions_base["tray"]
    tray_rotation = rotations.batch(observation.object_quats_base["tray"])
    local = tray_rotation.inv().apply(np.array([xy[0], xy[1], tray_position[2]]) - tray_position)
    half_x, half_y = objects.TRAY_SIZE_M[0] / 2, objects.TRAY_SIZE_M[1] / 2
    if abs(local[0]) <= half_x and abs(local[1]) <= half_y:
        heights.append(float(tray_position[2]) + objects.TRAY_SIZE_M[2])
    pedestal = observation.object_positions_base["pedestal"]
    if np.linalg.norm(np.asarray(xy) - pedestal[:2]) <= objects.PEDESTAL_RADIUS_M + objects.BOWL.outer_radius:
        heights.append(float(pedestal[2]) + objects.PEDESTAL_HEIGHT_M)
    return max(heights)


def bowl_gap_m(observation: Observation) -> float:
    """How far the bowl's bottom can still go down before it is `BOWL_CLEARANCE_M` above its support."""
    bowl = observation.object_positions_base["bowl"]  # the bowl's frame sits at its bottom
    return float(bowl[2] - support_height_m(observation, bowl[:2]) - BOWL_CLEARANCE_M)


@dataclass(frozen=True)
class CorrectionMotion:
    """One sampled correction: intent, speed (m/s or rad/s), duration (s), and for tilt-cup the
    pouring target it tips towards."""

    intent: str
    speed: float
    duration_s: float
    pour_target: str | None = None

    def twist_base(self, observation: Observation, period_s: float) -> np.ndarray | None:
        """The twist for this control step, or None once the motion has nothing left to do."""
        if self.intent in CORRECTION_IDS:
            return self.speed * correction_twist_base(self.intent)
        if self.intent == "lower-bowl":
            gap = bowl_gap_m(observation)
            if gap <= 0.005:
                return None
            return np.array([0.0, 0.0, -min(self.speed, gap / period_s), 0.0, 0.0, 0.0])
        if self.intent == "tilt-cup":
            if tilt_from_upright_rad(observation.object_quats_base["cup"]) >= MAX_CUP_TILT_RAD:
                return None
            assert self.pour_target is not None
            towards = observation.object_positions_base[self.pour_target][:2] - observation.object_positions_base["cup"][:2]
            direction = np.array([towards[0], towards[1], 0.0]) / max(float(np.linalg.norm(towards)), 1e-9)
            axis = np.cross([0.0, 0.0, 1.0], direction)
            return np.concatenate([np.zeros(3), self.speed * axis])
        raise KeyError(f"{self.intent!r} is not a correction or in-between intent")


def can_start(intent: str, observation: Observation, held_object: str | None) -> bool:
    """Whether a correction may start here: in-between ones need their object in the hand and room
    to act (the bowl at least `MIN_BOWL_DROP_M` above its stop, the cup still upright within 30 degrees)."""
    if intent in CORRECTION_IDS:
        return True
    if held_object != HELD_OBJECT[intent]:
        return False
    if intent == "lower-bowl":
        return bowl_gap_m(observation) >= MIN_BOWL_DROP_M
    return tilt_from_upright_rad(observation.object_quats_base["cup"]) <= math.radians(30.0)


def sample_motion(intent: str, task: str, rng: np.random.Generator) -> CorrectionMotion:
    """Random speed and duration for `intent`, started during a demonstration of `task`."""
    rotational = intent in ("twist-left", "twist-right", "tilt-cup")
    speed = float(rng.uniform(*(ANGULAR_SPEED_RAD_S if rotational else LINEAR_SPEED_M_S)))
    return CorrectionMotion(
        intent, speed, float(rng.uniform(*DURATION_S)), TASK_SPECS[task].target if intent == "tilt-cup" and TASK_SPECS[task].pours else None
    )
