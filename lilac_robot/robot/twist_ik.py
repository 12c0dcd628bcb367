# Exercised by tests/test_sim_robot.py, tests/test_teleop_step_ik.py
"""`TwistIK`: differential inverse kinematics of the FR3 arm for `SimRobot` and the expert's labels.

The arm follows a commanded configuration q_ref. Each period the
TCP target is the pose at q_ref advanced by the held twist (v, w) in the base frame:

    p* = p(q_ref) + v T + r_p,        R* = exp([w] T) exp([r_R]) R(q_ref)

where (r_p, r_R) is the *tracking residual*: the part of the previous period's target that its
step did not reach, r_p = p*_prev - p(q_ref), r_R = log(R*_prev R(q_ref)^T). One linearised QP step
misses a curved motion by a second-order error (~3 % of a 0.2 m/s approach, always to the same
side), so without the residual a held twist drifts off its line and a learned control space fitted
to the arm's motion sees every commanded direction bent. The residual is carried only while a twist
is held, only while it stays within `RESIDUAL_MAX_M` / `RESIDUAL_MAX_RAD` (beyond them a limit held
the arm back, and carrying it would wind up), and it is dropped on a zero twist, on reset and when
q_ref is resynchronised;
and mink solves the QP  min_qdot  |J qdot T - e(p*, R*)|^2 + c_post |qdot T - (q_home - q_ref)|^2
+ damping (orientation residual weighted by `ORIENTATION_COST`), subject to joint position limits (reached with gain 0.95) and the FR3's published
joint velocity limits (`JOINT_SPEED_LIMITS_RAD_S`); the small posture term (c_post) uses the
redundant DoF to stay near the home pose. Both limits bound each joint's step separately, so they
reach DAQP as one box  lo <= qdot T <= hi  (lo, hi the tighter of the two per joint), and the QP
is assembled from mink's task residuals into buffers allocated once: the same problem as
`mink.solve_ik` with these tasks and limits, at a fraction of its per-call overhead.

Units: m, rad, s; twists (vx, vy, vz, wx, wy, wz) in m/s and rad/s, base frame.
"""

from __future__ import annotations

import math
from typing import Final

import daqp
import mink
import mujoco
import numpy as np

from lilac_robot.robot.base import ARM_DOF
from lilac_robot.robot.kinematics import JOINT_SPEED_LIMITS_RAD_S
from lilac_robot.world.arm import HOME_JOINT_POSITIONS
from lilac_robot.world.scene_build import ARM_JOINTS, TCP_SITE, build_arm_model

POSTURE_COST: Final[float] = 1e-3
# Per-period orientation errors (rad) are ~10x position errors (m) at the speeds used, so this
# weight makes the QP give up orientation before position when both cannot be met.
ORIENTATION_COST: Final[float] = 0.1
IK_DAMPING: Final[float] = 1e-4
# A carried tracking residual stays inside the safety filter's 3 mm geometry margin.
RESIDUAL_MAX_M: Final[float] = 0.002
RESIDUAL_MAX_RAD: Final[float] = 0.02


class TwistIK:
    """mink differential IK on the FR3 arm model: one twist over one period -> joint velocities."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        model = build_arm_model()
        self.configuration = mink.Configuration(model)
        self._q = model.qpos0.copy()
        self.frame_task = mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=ORIENTATION_COST, gain=1.0)
        self.posture_task = mink.PostureTask(model, cost=POSTURE_COST)
        posture = model.qpos0.copy()
        posture[:ARM_DOF] = HOME_JOINT_POSITIONS
        self.posture_task.set_target(posture)
        speed_limits = {name: limit for name, limit in zip(ARM_JOINTS, JOINT_SPEED_LIMITS_RAD_S)}
        speed_limits.update({"finger_joint1": 1e-6, "finger_joint2": 1e-6})
        self.tasks = (self.frame_task, self.posture_task)
        self.position_limit = mink.ConfigurationLimit(model, gain=0.95)
        self.limits = [self.position_limit, mink.VelocityLimit(model, speed_limits)]
        nv = model.nv
        # The speed limit does not depend on q: its box is computed once.
        self._speed_lower, self._speed_upper = _step_box(self.limits[1], self.configuration, period_s)
        self._position_box = _PositionBox(self.position_limit, self.configuration, period_s)
        self._lower, self._upper = np.empty(nv), np.empty(nv)
        # The posture task's Jacobian is the identity whatever q (mink's PostureTask, no free
        # joints here), so its cost-weighted Jacobian W_p and its Hessian term W_p^T W_p are constant.
        self._posture_weighted_jacobian = self.posture_task.compute_qp_residual(self.configuration)[0]
        self._posture_hessian = self._posture_weighted_jacobian.T @ self._posture_weighted_jacobian
        self._hessian, self._gradient = np.empty((nv, nv)), np.empty(nv)
        self._no_general_constraints = np.empty((0, nv))
        self._tcp_site = model.site(TCP_SITE).id
        self._tcp_quat, self._turn, self._target_quat = np.empty(4), np.empty(4), np.empty(4)
        self._target_wxyz_xyz = np.empty(7)
        self._sense = np.zeros(nv, dtype=np.intc)
        self._previous_target = np.empty(7)  # wxyz_xyz of the last target, valid while _has_previous_target
        self._has_previous_target = False
        self._inverse_quat, self._residual_quat, self._residual_rotvec = np.empty(4), np.empty(4), np.empty(3)

    def joint_velocities(self, q_ref: np.ndarray, twist_base: np.ndarray) -> np.ndarray:
        """(7,) joint rates (rad/s) that carry the TCP along `twist_base` for one period from q_ref."""
        if not np.any(twist_base):
            self.forget_residual()
            return np.zeros(ARM_DOF)
        self.set_target(q_ref, twist_base)
        return self.solve()[:ARM_DOF]

    def forget_residual(self) -> None:
        """Drop the tracking residual (the next target starts from the pose at q_ref alone)."""
        self._has_previous_target = False

    def set_target(self, q_ref: np.ndarray, twist_base: np.ndarray) -> None:
        """Kinematics at q_ref (one mj_kinematics + mj_comPos) and the TCP target one period ahead.

        The target's orientation is exp([w] T) R as the quaternion product
        (cos(|w| T / 2), sin(|w| T / 2) w / |w|) (x) q(q_ref), computed with MuJoCo's routines.
        """
        self._q[:ARM_DOF] = q_ref
        self.configuration.update(self._q)
        data = self.configuration.data
        target = self._target_wxyz_xyz
        mujoco.mju_mat2Quat(self._tcp_quat, data.site_xmat[self._tcp_site])
        wx, wy, wz = twist_base[3:]
        rate = math.sqrt(wx * wx + wy * wy + wz * wz)
        if rate > 0.0:
            half_angle = 0.5 * rate * self.period_s
            scale = math.sin(half_angle) / rate
            self._turn[:] = (math.cos(half_angle), scale * wx, scale * wy, scale * wz)
            mujoco.mju_mulQuat(self._target_quat, self._turn, self._tcp_quat)
        else:
            self._target_quat[:] = self._tcp_quat
        target[:4] = self._target_quat
        target[4:] = data.site_xpos[self._tcp_site] + twist_base[:3] * self.period_s
        if self._has_previous_target:
            self._add_residual(target, data.site_xpos[self._tcp_site])
        self._previous_target[:] = target
        self._has_previous_target = True
        self.frame_task.set_target(mink.SE3(wxyz_xyz=target))

    def _add_residual(self, target: np.ndarray, tcp_position: np.ndarray) -> None:
        """Add the tracking residual (module docstring) to `target` (wxyz_xyz), each part only
        within its bound."""
        previous = self._previous_target
        dx, dy, dz = previous[4] - tcp_position[0], previous[5] - tcp_position[1], previous[6] - tcp_position[2]
        if dx * dx + dy * dy + dz * dz < RESIDUAL_MAX_M * RESIDUAL_MAX_M:
            target[4] += dx
            target[5] += dy
            target[6] += dz
        mujoco.mju_negQuat(self._inverse_quat, self._tcp_quat)
        mujoco.mju_mulQuat(self._residual_quat, previous[:4], self._inverse_quat)
        mujoco.mju_quat2Vel(self._residual_rotvec, self._residual_quat, 1.0)
        if float(self._residual_rotvec @ self._residual_rotvec) < RESIDUAL_MAX_RAD * RESIDUAL_MAX_RAD:
            mujoco.mju_mulQuat(self._target_quat, self._residual_quat, target[:4])
            target[:4] = self._target_quat

    def solve(self) -> np.ndarray:
        """(nv,) joint rates, rad/s: mink's QP for `tasks` and `limits` at the current target.

        With W, e the stacked cost-weighted task Jacobians and errors and mu their
        Levenberg-Marquardt terms:  min_dq 1/2 dq^T (W^T W + (damping + mu) I) dq - (e^T W) dq
        subject to the box of both limits; returns dq / T. Raises `mink.NoSolutionFound`.
        The frame task's rows come from mink's `compute_qp_residual`; the posture task's weighted
        error is mink's cost * (-gain * e(q)) with e(q) from its `compute_error`, its weighted
        Jacobian the constant W_p (so W^T W = W_f^T W_f + W_p^T W_p).
        """
        posture = self.posture_task
        frame_jacobian, frame_error, mu = self.frame_task.compute_qp_residual(self.configuration)
        posture_error = posture.cost * (-posture.gain * posture.compute_error(self.configuration))
        mu += IK_DAMPING + posture.lm_damping * float(posture_error @ posture_error)
        np.matmul(frame_jacobian.T, frame_jacobian, out=self._hessian)
        self._hessian += self._posture_hessian
        self._hessian.flat[:: self._hessian.shape[0] + 1] += mu
        np.matmul(frame_error, frame_jacobian, out=self._gradient)
        self._gradient += posture_error @ self._posture_weighted_jacobian
        np.negative(self._gradient, out=self._gradient)
        position_lower, position_upper = self._position_box.at(self.configuration.q)
        np.maximum(position_lower, self._speed_lower, out=self._lower)
        np.minimum(position_upper, self._speed_upper, out=self._upper)
        step, _, exitflag, _ = daqp.solve(
            self._hessian, self._gradient, self._no_general_constraints, self._upper, self._lower, self._sense
        )
        if exitflag <= 0:
            raise mink.NoSolutionFound("daqp")
        return step / self.period_s


_UNBOUNDED: Final[float] = 1e30  # DAQP's "no bound"


def _step_box(limit: mink.Limit, configuration: mink.Configuration, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A mink limit whose rows bound single joints, G = [P; -P] (hinge/slide joints), as (lo, hi) on dq."""
    nv = configuration.model.nv
    constraint = limit.compute_qp_inequalities(configuration, period_s)
    lower, upper = np.full(nv, -_UNBOUNDED), np.full(nv, _UNBOUNDED)
    if constraint.inactive:
        return lower, upper
    assert constraint.G is not None and constraint.h is not None  # an active constraint has both
    indices = getattr(limit, "indices")  # the joint limits' indices; mink's base class declares none
    n = len(indices)
    projection = np.eye(nv)[indices]
    if constraint.G.shape != (2 * n, nv) or not (
        np.array_equal(constraint.G[:n], projection) and np.array_equal(constraint.G[n:], -projection)
    ):
        raise ValueError(f"{type(limit).__name__} does not bound single joints as [P; -P]; it cannot be a box")
    upper[indices] = constraint.h[:n]
    lower[indices] = -constraint.h[n:]
    return lower, upper


class _PositionBox:
    """mink's `ConfigurationLimit` as a box on dq, evaluated without building its (G, h) each step.

    For hinge and slide joints (q and dq share indices) the limit is
    gain (q_min - q) <= dq <= gain (q_max - q) on its `indices`; the constructor checks this
    against mink's own (G, h) at the current q.
    """

    def __init__(self, limit: mink.ConfigurationLimit, configuration: mink.Configuration, period_s: float):
        model = configuration.model
        if model.nq != model.nv:
            raise ValueError("the IK model must have only hinge and slide joints (nq == nv)")
        self._indices = np.asarray(limit.indices)
        self._gain = limit.gain
        self._q_min, self._q_max = limit.lower[self._indices], limit.upper[self._indices]
        self._lower, self._upper = np.full(model.nv, -_UNBOUNDED), np.full(model.nv, _UNBOUNDED)
        expected = _step_box(limit, configuration, period_s)
        if not all(np.allclose(mine, theirs, rtol=0, atol=1e-12) for mine, theirs in zip(self.at(configuration.q), expected)):
            raise ValueError("ConfigurationLimit is not the box gain (q_min - q) <= dq <= gain (q_max - q)")

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) on dq at configuration q (views of buffers reused on the next call)."""
        q_limited = q[self._indices]
        self._lower[self._indices] = self._gain * (self._q_min - q_limited)
        self._upper[self._indices] = self._gain * (self._q_max - q_limited)
        return self._lower, self._upper
