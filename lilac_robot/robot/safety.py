"""The safety filter every command passes through on its way to a robot backend.

`SafetyFilter(robot, limits)` is itself a `Robot`: it wraps any backend and forwards only commands
that keep inside `SafetyLimits`. For a command (twist_base = (v, w), gripper) it

1. rejects malformed input: a twist that is not a finite, real-valued array of shape (6,) or a
   gripper that is not a finite real number in [0, 1] becomes zero velocity with the gripper left
   as it was, and logs one error (python `logging`, logger `lilac_robot.robot.safety`);
2. scales v down to |v| <= max_linear_speed (m/s) and w down to |w| <= max_angular_speed (rad/s),
   each keeping its direction;
3. keeps the geometry the flange carries (link 7, the hand, both fingers over their whole stroke:
   the points P_k of `flange_geometry.flange_geometry_points_tcp`, TCP frame) inside the workspace
   box shrunk by `geometry_margin_m`, [lo + m, hi - m], over the next control period
   dt = 1 / control_rate_hz (see "Workspace" below), and the wrist links 5 and 6
   (`flange_geometry.wrist_geometry_points_link`, which reach the table first with the hand tilted
   towards it) above the shrunk box's floor, their points predicted to turn rigidly with the TCP.

Workspace. TCP poses (p, R) come from the analytic forward kinematics (`kinematics.tcp_transform`)
of the observed joint positions and, when the backend reports one, of its servo reference
(`Observation.reference_joint_positions`: contact can hold the arm back while the reference the
servos drive to runs on, past a face). From each, the commanded pose one period ahead is

    p' = p + v dt,        R' = exp([w] dt) R,

which puts point k at p' + R' P_k. Per base axis i, let low_i(R) = min_k (R P_k)_i and
high_i(R) = max_k (R P_k)_i be the geometry's extent about the TCP. The geometry's lowest point
p_i + low_i(R) may move down by at most room(max(0, p_i + low_i(R) - (lo_i + m))) and its highest
up by at most room(max(0, hi_i - m - p_i - high_i(R))), with room(d) = min(c d, s_brake(d))
(`workspace_guard.face_room`): c = 1 - exp(-dt / APPROACH_TIME_S) (`closing_fraction`, closing on
a face exponentially with a 0.1 s time constant at any rate, rather than stopping dead on it,
which the servos would overshoot) and s_brake(d) the most that still stops within d braking at
0.5 m/s^2 (`braking_room`: a fast approach slows by at most 0.05 m/s per 10 Hz period, which the
servos follow). Inside the shrunk box the geometry stays inside, and already outside it may
move back in but not further out. For a given rotation that bounds v_i to an interval [a_i, b_i]
(the tightest over the poses); v_i is clipped into it, which only shortens v_i (never reverses
it) when 0 or v_i's side of 0 meets the interval. If the full rotation w leaves no such v (it
would swing the hand into a face), w is scaled down by the largest factor in [0, 1] found by
bisection (1/128 resolution) that does; without rotation v = 0 always fits. The margin m covers
the servos' overshoot past a commanded stop, measured on the simulated arm in
`tests/test_safety_geometry.py` (under 3 mm at 10 Hz while rolling at the full rate).

Joint velocities. `command_joint_velocity(q_dot, gripper)` is the same filter for a backend that
takes joint velocities (`base.JointVelocityRobot`; LILA's action space): malformed input is
rejected as in 1., and `joint_guard.JointVelocityGuard` scales q_dot down to the joint speed
limits, clips each joint so it closes on its range no faster than the geometry closes on a face,
and scales the result to keep the Cartesian speed and the workspace box of the TCP twist
J(q) q_dot the motion makes within the limits (its docstring states the maths).

A deadman stops the robot when no command arrives for `command_timeout_s`: for `realtime`
backends a watchdog thread commands zero velocity (gripper unchanged) once the last command is
older than that; `check_deadman()` performs one such check against the injectable clock. The
filter counts what it did (`counters`) for session logs.

Every call into the wrapped backend holds one lock, so the watchdog and the caller never interleave.
"""

from __future__ import annotations

import logging
import math
import numbers
import threading
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from lilac_robot.errors import RobotFault
from lilac_robot.robot.base import ARM_DOF, GRIPPER_CLOSED, GRIPPER_OPEN, TWIST_DIM, JointVelocityRobot, Observation, Robot
from lilac_robot.robot.flange_geometry import WRIST_LINKS
from lilac_robot.robot.joint_guard import JointVelocityGuard
from lilac_robot.robot.kinematics import FLANGE_TO_TCP, link_transforms, tcp_jacobian
from lilac_robot.robot.safety_limits import SafetyLimits, as_real_vector
from lilac_robot.robot.workspace_guard import WorkspaceGuard

logger = logging.getLogger(__name__)


@dataclass
class SafetyCounters:
    """What the filter did since construction (for session logs)."""

    commands: int = 0
    rejected: int = 0
    speed_clipped: int = 0
    workspace_clipped: int = 0
    deadman_stops: int = 0
    joint_limit_clipped: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def _validated(twist_base: object, gripper: object) -> tuple[np.ndarray, float] | str:
    """(twist (6,) float64, gripper float) if the command may reach the robot, else the reason it may not."""
    twist = as_real_vector(twist_base, TWIST_DIM)
    if twist is None:
        return f"the twist must be 6 real numbers (vx, vy, vz m/s, wx, wy, wz rad/s), got {_short_repr(twist_base)}"
    if not np.isfinite(twist).all():
        return f"the twist has NaN or infinite entries: {twist.tolist()}"
    gripper_value = _as_gripper_value(gripper)
    if gripper_value is None or not GRIPPER_OPEN <= gripper_value <= GRIPPER_CLOSED:  # NaN fails this too
        return f"the gripper must be a number in [0, 1] (0 open, 1 closed), got {_short_repr(gripper)}"
    return twist, gripper_value


def _validated_joint_velocities(joint_velocities: object, gripper: object) -> tuple[np.ndarray, float] | str:
    """(joint velocities (7,) float64, gripper float) if the command may reach the robot, else the reason it may not."""
    q_dot = as_real_vector(joint_velocities, ARM_DOF)
    if q_dot is None:
        return f"the joint velocities must be {ARM_DOF} real numbers (rad/s), got {_short_repr(joint_velocities)}"
    if not np.isfinite(q_dot).all():
        return f"the joint velocities have NaN or infinite entries: {q_dot.tolist()}"
    validated = _validated(np.zeros(TWIST_DIM), gripper)
    return validated if isinstance(validated, str) else (q_dot, validated[1])


def _as_gripper_value(gripper: object) -> float | None:
    """`gripper` as a float if it is a real scalar (Python or numpy, bools as 0/1), else None."""
    if not isinstance(gripper, (numbers.Real, np.bool_)):
        return None
    try:
        return float(gripper)
    except Exception:  # a numbers.Real subclass's __float__ may raise anything
        return None


def _short_repr(value: object, limit: int = 120) -> str:
    try:
        text = repr(value)
    except Exception:
        text = f"<unprintable {type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _limit_norm(x: float, y: float, z: float, max_norm: float) -> tuple[tuple[float, float, float], bool]:
    """(x, y, z) scaled down to norm <= max_norm keeping its direction; also whether it was scaled.

    Normalises by the largest component first so that huge finite inputs do not overflow (the
    scaled vector's norm lies in [1, sqrt(3)]). Plain floats: a 3-vector costs less this way than
    as numpy calls.
    """
    largest = max(abs(x), abs(y), abs(z))
    if largest == 0.0:
        return (x, y, z), False
    ux, uy, uz = x / largest, y / largest, z / largest
    unit_norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    if unit_norm <= max_norm / largest:
        return (x, y, z), False
    return (ux / unit_norm * max_norm, uy / unit_norm * max_norm, uz / unit_norm * max_norm), True


class SafetyFilter:
    """A `Robot` that forwards only safe commands to the backend it wraps (see the module docstring)."""

    def __init__(self, robot: Robot, limits: SafetyLimits | None = None, *, clock: Callable[[], float] = time.monotonic) -> None:
        self._robot = robot
        self.limits = limits if limits is not None else SafetyLimits()
        self._workspace = WorkspaceGuard(self.limits)
        self._joint_guard = JointVelocityGuard(self.limits, self._workspace)
        self._clock = clock
        self._lock = threading.RLock()
        self._counters = SafetyCounters()
        self._gripper = GRIPPER_OPEN
        self._last_command_time_s: float | None = None
        self._stopped_by_deadman = False
        self.last_twist_base = np.zeros(TWIST_DIM)
        """The twist most recently forwarded to the backend (m/s, rad/s, base frame)."""
        self._stop_watchdog = threading.Event()
        self._watchdog: threading.Thread | None = None
        if robot.realtime:
            self._watchdog = threading.Thread(target=self._watch, name="lilac-deadman", daemon=True)
            self._watchdog.start()

    @property
    def control_rate_hz(self) -> float:
        return self._robot.control_rate_hz

    @property
    def realtime(self) -> bool:
        return self._robot.realtime

    @property
    def counters(self) -> SafetyCounters:
        """A snapshot of the counters."""
        with self._lock:
            return SafetyCounters(**self._counters.as_dict())

    @property
    def last_gripper(self) -> float:
        """The gripper value most recently forwarded (0 open, 1 closed)."""
        return self._gripper

    def reset(self, seed: int | None = None) -> Observation:
        """Reset the backend; the held gripper becomes open (backends start with the hand open)."""
        with self._lock:
            observation = self._robot.reset(seed)
            self._gripper = GRIPPER_OPEN
            self._last_command_time_s = None
            self._stopped_by_deadman = False
            self.last_twist_base = np.zeros(TWIST_DIM)
            return observation

    def observe(self) -> Observation:
        with self._lock:
            return self._robot.observe()

    def command(self, twist_base: object, gripper: object) -> None:
        """Filter (twist_base, gripper) as the module docstring states and forward the result.

        If anything fails on the way (the backend's observation, a bug, the backend's command
        itself), the backend is commanded zero velocity with the gripper unchanged before the
        exception propagates, so it never keeps moving on an earlier twist.
        """
        with self._lock:
            self._counters.commands += 1
            try:
                validated = _validated(twist_base, gripper)
                if isinstance(validated, str):
                    self._counters.rejected += 1
                    logger.error("rejected a robot command (%s); commanding zero velocity, gripper unchanged", validated)
                    safe_twist, safe_gripper = np.zeros(TWIST_DIM), self._gripper
                else:
                    twist, safe_gripper = validated
                    safe_twist = self._limit(twist)
                self._forward(safe_twist, safe_gripper)
            except BaseException:
                self._stop_after_failure()
                raise
            self._last_command_time_s = self._clock()
            self._stopped_by_deadman = False

    def command_joint_velocity(self, joint_velocities: object, gripper: object) -> None:
        """Filter a joint-velocity command (7,) rad/s held for one period (LILA's action space) and
        forward it to the backend's `command_joint_velocity` (a `JointVelocityRobot`).

        Malformed input (not 7 finite real numbers, or a bad gripper) becomes zero velocity with
        the gripper unchanged and one logged error; a valid command is limited by
        `joint_guard.JointVelocityGuard` (joint speed, joint range, the Cartesian speed of the
        motion it makes and the workspace box). Failures stop the robot as `command` does.
        """
        if not isinstance(self._robot, JointVelocityRobot):
            raise TypeError(f"{type(self._robot).__name__} takes no joint-velocity commands (it has no command_joint_velocity)")
        with self._lock:
            self._counters.commands += 1
            try:
                validated = _validated_joint_velocities(joint_velocities, gripper)
                if isinstance(validated, str):
                    self._counters.rejected += 1
                    logger.error("rejected a joint-velocity command (%s); commanding zero velocity, gripper unchanged", validated)
                    safe, safe_gripper, twist = np.zeros(ARM_DOF), self._gripper, np.zeros(TWIST_DIM)
                else:
                    requested, safe_gripper = validated
                    configurations = _joint_configurations(self._robot.observe())
                    result = self._joint_guard.limit(configurations, requested, 1.0 / self._robot.control_rate_hz)
                    self._counters.speed_clipped += result.speed_clipped
                    self._counters.joint_limit_clipped += result.joint_limit_clipped
                    self._counters.workspace_clipped += result.workspace_clipped
                    safe = result.joint_velocities
                    twist = tcp_jacobian(configurations[0]) @ safe
                self._robot.command_joint_velocity(safe, safe_gripper)
                self.last_twist_base, self._gripper = twist, safe_gripper
            except BaseException:
                self._stop_after_failure()
                raise
            self._last_command_time_s = self._clock()
            self._stopped_by_deadman = False

    def _stop_after_failure(self) -> None:
        """Command zero velocity (gripper unchanged) after a failure; a second failure is logged, not raised."""
        logger.error("a robot command failed inside the safety filter; commanding zero velocity, gripper unchanged")
        try:
            self._forward(np.zeros(TWIST_DIM), self._gripper)
        except BaseException:
            logger.exception("the safety filter could not stop the robot after a failed command")

    def check_deadman(self) -> bool:
        """Stop the robot if the last command is older than the timeout; True if it stopped it now."""
        with self._lock:
            if self._last_command_time_s is None or self._stopped_by_deadman:
                return False
            age_s = self._clock() - self._last_command_time_s
            if age_s <= self.limits.command_timeout_s:
                return False
            logger.warning("no robot command for %.3f s (deadman %.3f s): stopping the robot", age_s, self.limits.command_timeout_s)
            self._stopped_by_deadman = True  # set first: a failing backend is tried once, not every poll
            self._counters.deadman_stops += 1
            self._forward(np.zeros(TWIST_DIM), self._gripper)
            return True

    def close(self) -> None:
        """Stop the watchdog, then close the backend (which stops the robot). Safe to call twice."""
        self._stop_watchdog.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=1.0)
        with self._lock:
            self._robot.close()

    def _limit(self, twist: np.ndarray) -> np.ndarray:
        vx, vy, vz, wx, wy, wz = twist.tolist()
        linear, linear_scaled = _limit_norm(vx, vy, vz, self.limits.max_linear_speed)
        angular, angular_scaled = _limit_norm(wx, wy, wz, self.limits.max_angular_speed)
        if linear_scaled or angular_scaled:
            self._counters.speed_clipped += 1
        frames = link_transforms(_joint_configurations(self._robot.observe()))
        tcp_poses = frames[:, -1] @ FLANGE_TO_TCP
        wrist_frames = frames[:, [link - 1 for link in WRIST_LINKS]]
        inside = self._workspace.limit(tcp_poses, wrist_frames, np.array(linear), np.array(angular), 1.0 / self._robot.control_rate_hz)
        if inside is not None:
            self._counters.workspace_clipped += 1
            return np.concatenate(inside)
        return np.array([*linear, *angular])

    def _forward(self, twist_base: np.ndarray, gripper: float) -> None:
        self._robot.command(twist_base, gripper)
        self.last_twist_base = twist_base
        self._gripper = gripper

    def _watch(self) -> None:
        poll_s = min(max(self.limits.command_timeout_s / 5, 0.005), 0.05)
        while not self._stop_watchdog.wait(poll_s):
            try:
                self.check_deadman()
            except Exception:  # a failing backend must not kill the watchdog silently
                logger.exception("the deadman watchdog could not stop the robot")


def _joint_configurations(observation: Observation) -> np.ndarray:
    """(n, 7) rad: the measured joint positions, then the servo reference when the backend reports one.

    Raises `RobotFault` unless each is 7 finite numbers.
    """
    configurations = []
    for name in ("joint_positions", "reference_joint_positions"):
        value = getattr(observation, name)
        if value is None and name == "reference_joint_positions":
            continue
        q = as_real_vector(value, ARM_DOF)
        if q is None or not np.isfinite(q).all():
            raise RobotFault(f"the robot reported {name.replace('_', ' ')} that are not {ARM_DOF} finite numbers ({_short_repr(value)})")
        configurations.append(q)
    return np.array(configurations)
