# Exercised by tests/test_safety_joint_velocity.py
"""`JointVelocityGuard`: the joint-velocity command path of `robot/safety.py` (LILA's action space).

A joint-velocity command q_dot (7,) rad/s, held for one control period T, must meet every limit
at every configuration q_k the backend reports (the measured joints and the servo reference):

1. joint speed: |q_dot_i| <= f L_i, with L_i the FR3's datasheet limits
   (`kinematics.JOINT_SPEED_LIMITS_RAD_S`) and f = `SafetyLimits.max_joint_speed_fraction`;
   q_dot is scaled down as a whole (its direction kept) to meet it;
2. joint range: joint i may close on its limit shrunk by the margin m_q
   (`SafetyLimits.joint_limit_margin_rad`) by at most c of the distance left, the rule of the
   workspace box (`workspace_guard.closing_fraction`, c = 1 - exp(-T / 0.1 s)):
   c min(0, lo_i + m_q - q_i) <= q_dot_i T <= c max(0, hi_i - m_q - q_i), so a joint inside the
   shrunk range stays inside and one already outside may come back but not go further out;
   each joint is clipped into its own interval (a joint at its limit stops there while the others
   move on: scaling the whole command would freeze the arm whenever one joint pressed on a limit);
3. Cartesian speed: the TCP twist the motion makes, [v; w] = J(q_k) q_dot
   (`kinematics.tcp_jacobian`), keeps |v| <= max_linear_speed and |w| <= max_angular_speed; the
   command is scaled by the largest factor s <= 1 that does;
4. workspace: the scaled twist must pass `WorkspaceGuard` unchanged at q_k (the hand, fingers
   and link 7 kept in the shrunk box, the wrist above its floor, as for a twist command). When it
   does not, s is lowered by bisection (1/128 of the factor of step 3); s = 0 always passes, and
   every command returned has passed all four checks (scaling keeps 1 and 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lilac_robot.robot.flange_geometry import WRIST_LINKS
from lilac_robot.robot.kinematics import (
    FLANGE_TO_TCP,
    JOINT_LOWER_LIMITS_RAD,
    JOINT_SPEED_LIMITS_RAD_S,
    JOINT_UPPER_LIMITS_RAD,
    link_transforms,
    tcp_jacobian,
)
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.robot.workspace_guard import WorkspaceGuard, closing_fraction


@dataclass(frozen=True)
class JointLimitResult:
    """The scaled command and which limits shortened it."""

    joint_velocities: np.ndarray  # (7,) rad/s
    speed_clipped: bool  # joint or Cartesian speed (steps 1 and 3)
    joint_limit_clipped: bool  # joint range (step 2)
    workspace_clipped: bool  # workspace box (step 4)


def _largest_factor(requested: np.ndarray, allowed_low: np.ndarray, allowed_high: np.ndarray) -> float:
    """The largest s in [0, 1] with allowed_low <= s requested <= allowed_high elementwise
    (allowed_low <= 0 <= allowed_high, so s = 0 always fits)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # huge requests give factors near 0, not warnings
        up = np.where(requested > 0, allowed_high / requested, np.inf)
        down = np.where(requested < 0, allowed_low / requested, np.inf)
    return max(min(1.0, float(np.min(up)), float(np.min(down))), 0.0)


class JointVelocityGuard:
    """Steps 1-4 of the module docstring for one `SafetyLimits`."""

    BISECTION_STEPS = 7

    def __init__(self, limits: SafetyLimits, workspace: WorkspaceGuard | None = None) -> None:
        self.limits = limits
        self._workspace = workspace if workspace is not None else WorkspaceGuard(limits)
        self._speed_limits = limits.max_joint_speed_fraction * JOINT_SPEED_LIMITS_RAD_S
        self._lower = JOINT_LOWER_LIMITS_RAD + limits.joint_limit_margin_rad
        self._upper = JOINT_UPPER_LIMITS_RAD - limits.joint_limit_margin_rad

    def limit(self, configurations: np.ndarray, joint_velocities: np.ndarray, period_s: float) -> JointLimitResult:
        """The safe command for `joint_velocities` (7,) rad/s held `period_s` s from each of
        `configurations` (n, 7) rad (the measured joints first, then the servo reference)."""
        requested = np.asarray(joint_velocities, dtype=float)
        speed = _largest_factor(requested, -self._speed_limits, self._speed_limits)
        closing = closing_fraction(period_s)
        q_dot = requested * speed
        for q in configurations:
            q_dot = np.clip(
                q_dot, closing * np.minimum(0.0, self._lower - q) / period_s, closing * np.maximum(0.0, self._upper - q) / period_s
            )
        joint_range_clipped = not np.array_equal(q_dot, requested * speed)
        jacobians = tcp_jacobian(configurations)
        twists = jacobians @ q_dot
        cartesian = min(self._cartesian_speed_factor(twist) for twist in twists)
        frames = link_transforms(configurations)
        tcp_poses = frames[:, -1] @ FLANGE_TO_TCP
        wrist_frames = frames[:, [link - 1 for link in WRIST_LINKS]]
        inside = self._workspace_factor(tcp_poses, wrist_frames, twists, cartesian, period_s)
        return JointLimitResult(
            joint_velocities=q_dot * inside,
            speed_clipped=min(speed, cartesian) < 1.0,
            joint_limit_clipped=joint_range_clipped,
            workspace_clipped=inside < cartesian,
        )

    def _cartesian_speed_factor(self, twist: np.ndarray) -> float:
        linear, angular = float(np.linalg.norm(twist[:3])), float(np.linalg.norm(twist[3:]))
        factor = 1.0
        if linear > self.limits.max_linear_speed:
            factor = self.limits.max_linear_speed / linear
        if angular > self.limits.max_angular_speed:
            factor = min(factor, self.limits.max_angular_speed / angular)
        return factor

    def _passes(self, tcp_poses: np.ndarray, wrist_frames: np.ndarray, twists: np.ndarray, factor: float, period_s: float) -> bool:
        """Whether the twists scaled by `factor` pass the workspace guard unchanged at every pose."""
        return all(
            self._workspace.limit(tcp_poses[k : k + 1], wrist_frames[k : k + 1], factor * twists[k, :3], factor * twists[k, 3:], period_s)
            is None
            for k in range(tcp_poses.shape[0])
        )

    def _workspace_factor(
        self, tcp_poses: np.ndarray, wrist_frames: np.ndarray, twists: np.ndarray, factor: float, period_s: float
    ) -> float:
        """`factor`, or the largest fraction of it found by bisection that passes the workspace guard."""
        if factor == 0.0 or self._passes(tcp_poses, wrist_frames, twists, factor, period_s):
            return factor
        feasible, infeasible = 0.0, factor
        for _ in range(self.BISECTION_STEPS):
            middle = 0.5 * (feasible + infeasible)
            if self._passes(tcp_poses, wrist_frames, twists, middle, period_s):
                feasible = middle
            else:
                infeasible = middle
        return feasible
