# Exercised by tests/test_safety.py
"""`WorkspaceGuard`: step 3 of `robot/safety.py` -- the twist that keeps the flange-carried geometry
inside the shrunk workspace box over the next control period and the wrist links above its floor
(the maths is the "Workspace" paragraph of `robot/safety.py`'s docstring).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from lilac_robot.robot.flange_geometry import flange_geometry_points_tcp, wrist_geometry_points_link
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.world import rotations

APPROACH_TIME_S: Final[float] = 0.1
"""Time constant of the geometry's approach to a face, s (`closing_fraction`)."""


BRAKING_DECELERATION_MPS2: Final[float] = 0.5
"""The deceleration the geometry's approach to a face is planned with, m/s^2 (`braking_room`)."""


def braking_room(distance_m: np.ndarray, period_s: float) -> np.ndarray:
    """The most the geometry may move towards a face `distance_m` (>= 0, m) away in one period T
    and still stop before it braking at a = `BRAKING_DECELERATION_MPS2`: the largest s with
    (s / T)^2 / (2 a) <= d - s, s = a T^2 (sqrt(1 + 2 d / (a T^2)) - 1). A fast approach thus slows
    down by at most a T per period, which the servos follow without overshooting the reference (a
    one-period drop from 0.2 to 0.06 m/s at 10 Hz overshot it by 12 mm); near the face, at the
    fine approach speeds, the exponential closing (`closing_fraction`) is the tighter bound (at
    10 Hz below d = 9.2 mm, where both allow 58 mm/s)."""
    scale = BRAKING_DECELERATION_MPS2 * period_s * period_s
    return scale * (np.sqrt(1.0 + 2.0 * distance_m / scale) - 1.0)


def closing_fraction(period_s: float) -> float:
    """c = 1 - exp(-T / APPROACH_TIME_S): the fraction of its distance to a face the geometry may
    close in one control period T, s. The approach is exponential with the same time constant at
    any rate (63 % of the distance per period at 10 Hz, 9.5 % at 100 Hz): the hand brakes on a face
    instead of stopping dead on it, and the servos' lag within a period (measured: up to 3.5 mm at
    10 Hz when the whole distance could close in one period) stays inside the margin. Far from a
    face `braking_room` is the tighter bound (`face_room` takes the smaller)."""
    return -math.expm1(-period_s / APPROACH_TIME_S)


def face_room(distance_m: np.ndarray, period_s: float) -> np.ndarray:
    """How far (>= 0, m) the geometry may move in one period T towards faces `distance_m` (>= 0, m)
    away: min(c d, `braking_room`(d)), c = `closing_fraction`(T)."""
    return np.minimum(closing_fraction(period_s) * distance_m, braking_room(distance_m, period_s))


def binding_distance(step_m: float, period_s: float) -> float:
    """The distance to a face (m) below which `face_room` allows less than a motion of `step_m`
    (m) in one period T: the larger of step / c and step + (step / T)^2 / (2 a), the inverses of
    the exponential closing and of `braking_room`."""
    braking = step_m + (step_m / period_s) ** 2 / (2.0 * BRAKING_DECELERATION_MPS2)
    return max(step_m / closing_fraction(period_s), braking)


class WorkspaceGuard:
    """Step 3 of the module docstring: the twist that keeps the flange geometry in the shrunk box
    and the wrist links above its floor."""

    BISECTION_STEPS = 7

    def __init__(self, limits: SafetyLimits) -> None:
        self._points = flange_geometry_points_tcp()
        self._reach_m = float(np.max(np.linalg.norm(self._points, axis=1)))
        self._wrist_points = wrist_geometry_points_link()
        self._wrist_radii_m = [float(np.max(np.linalg.norm(points, axis=1))) for points in self._wrist_points]
        self._inner_lower = limits.workspace_lower_base + limits.geometry_margin_m
        self._inner_upper = limits.workspace_upper_base - limits.geometry_margin_m
        self._inner_lower_floats = self._inner_lower.tolist()
        self._inner_upper_floats = self._inner_upper.tolist()
        self._floor_m = float(self._inner_lower[2])

    def _extents(self, rotations_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(low, high), (n, 3) each: the geometry's extent about the TCP for each R^T in `rotations_t` (n, 3, 3).

        One (N, 3) @ (3, 6n) product, [R^T, -R^T] side by side, and one max along its long axis.
        """
        n = rotations_t.shape[0]
        side_by_side = rotations_t.transpose(1, 0, 2).reshape(3, 3 * n)
        extremes = (self._points @ np.concatenate([-side_by_side, side_by_side], axis=1)).max(axis=0)
        return -extremes[: 3 * n].reshape(n, 3), extremes[3 * n :].reshape(n, 3)

    def _wrist_offsets(self, wrist_frames: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """(n, M, 3): every wrist hull point minus its pose's TCP position, m, base frame, from the
        wrist links' frames `wrist_frames` (n, L, 4, 4) and the TCP positions (n, 3)."""
        placed = [
            frames[:, None, :3, 3] + points @ frames[:, :3, :3].transpose(0, 2, 1)
            for points, frames in zip(self._wrist_points, wrist_frames.transpose(1, 0, 2, 3))
        ]
        return np.concatenate(placed, axis=1) - positions[:, None, :]

    def _far_from_every_face(self, positions: np.ndarray, wrist_frames: np.ndarray, speed: float, turn_rad: float, period_s: float) -> bool:
        """No face of the shrunk box bounds this period's motion, whatever the rotation: every point
        is farther from every face than `binding_distance` of the most it can move: a point at
        distance r from the TCP moves at most speed T + r turn, no flange point is farther than the
        reach from its TCP, and a wrist point lies within its radius of its link's origin."""
        step = speed * period_s
        clearance = self._reach_m + binding_distance(step + self._reach_m * turn_rad, period_s)
        for position in positions.tolist():
            for p, lo, hi in zip(position, self._inner_lower_floats, self._inner_upper_floats):
                if not lo < p - clearance or not p + clearance < hi:
                    return False
        for position, frames in zip(positions.tolist(), wrist_frames[:, :, :3, 3].tolist()):
            for origin, radius in zip(frames, self._wrist_radii_m):
                distance = math.dist(origin, position) + radius
                if not origin[2] - radius - binding_distance(step + distance * turn_rad, period_s) > self._floor_m:
                    return False
        return True

    def limit(
        self, tcp_poses: np.ndarray, wrist_frames: np.ndarray, linear: np.ndarray, angular: np.ndarray, period_s: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(v', w') when (v, w) must change to keep the geometry in at every pose; None when it may pass.

        `tcp_poses` (n, 4, 4) are TCP poses T_base_tcp the twist is applied from (the measured one
        and the backend's servo reference), `wrist_frames` (n, L, 4, 4) the wrist links' frames
        T_base_link at the same configurations; `linear` m/s and `angular` rad/s the speed-limited
        twist, base frame. The bounds on v of every pose hold together.
        """
        positions = tcp_poses[:, :3, 3]
        vx, vy, vz = linear.tolist()
        wx, wy, wz = angular.tolist()
        speed, turn_rad = math.sqrt(vx * vx + vy * vy + vz * vz), math.sqrt(wx * wx + wy * wy + wz * wz) * period_s
        if self._far_from_every_face(positions, wrist_frames, speed, turn_rad, period_s):
            return None
        rotations_t = tcp_poses[:, :3, :3].transpose(0, 2, 1)
        low, high = self._extents(rotations_t)
        wrist_offsets = self._wrist_offsets(wrist_frames, positions)
        wrist_low = wrist_offsets[:, :, 2].min(axis=1)
        # How far each pose's lowest / highest point may move along each axis this period (<= 0 / >= 0).
        room_down = -face_room(np.maximum(0.0, positions + low - self._inner_lower), period_s)
        room_up = face_room(np.maximum(0.0, self._inner_upper - (positions + high)), period_s)
        wrist_room_down = -face_room(np.maximum(0.0, positions[:, 2] + wrist_low - self._floor_m), period_s)

        def velocity_bounds(scale: float) -> tuple[np.ndarray, np.ndarray]:
            """[a, b] on v with w scaled by `scale`: each rotation's own shift of the extremes taken off the room."""
            if scale == 0.0:
                lower, upper = room_down.max(axis=0) / period_s, room_up.min(axis=0) / period_s
                lower[2] = max(lower[2], wrist_room_down.max() / period_s)
                return lower, upper
            turn = rotations.turn_matrix(angular * scale, period_s)
            turned_low, turned_high = self._extents(rotations_t @ turn.T)
            turned_wrist_low = (wrist_offsets @ turn[2]).min(axis=1)
            lower = (room_down - (turned_low - low)).max(axis=0) / period_s
            upper = (room_up - (turned_high - high)).min(axis=0) / period_s
            lower[2] = max(lower[2], (wrist_room_down - (turned_wrist_low - wrist_low)).max() / period_s)
            return lower, upper

        def fits(bounds: tuple[np.ndarray, np.ndarray]) -> bool:
            """Some v_i in [a_i, b_i] between 0 and the commanded v_i, on every axis."""
            lower, upper = bounds
            return bool(np.all(np.maximum(lower, np.minimum(0.0, linear)) <= np.minimum(upper, np.maximum(0.0, linear))))

        scale, bounds = 1.0, velocity_bounds(1.0)
        if not fits(bounds):
            feasible, infeasible, bounds = 0.0, 1.0, velocity_bounds(0.0)
            for _ in range(self.BISECTION_STEPS):
                middle = 0.5 * (feasible + infeasible)
                trial = velocity_bounds(middle)
                if fits(trial):
                    feasible, bounds = middle, trial
                else:
                    infeasible = middle
            scale = feasible
        clipped = np.clip(linear, *bounds)
        if scale == 1.0 and np.array_equal(clipped, linear):
            return None
        return clipped, angular * scale
