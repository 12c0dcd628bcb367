"""The safety filter every command passes through on its way to a robot backend.

`SafetyFilter(robot, limits)` is itself a `Robot`: it wraps any backend and forwards only commands
that keep inside `SafetyLimits`. For a command (twist_base = (v, w), gripper) it

1. rejects malformed input: a twist that is not a finite, real-valued array of shape (6,) or a
   gripper that is not a finite real number in [0, 1] becomes zero velocity with the gripper left
   as it was, and logs one error (python `logging`, logger `lilac_robot.robot.safety`);
2. scales v down to |v| <= max_linear_speed (m/s) and w down to |w| <= max_angular_speed (rad/s),
   each keeping its direction;
3. clips, per axis, the linear velocity that would carry the TCP out of the workspace box within
   one control period dt = 1 / control_rate_hz:  v_i is clipped to
   [min(0, (lo_i - p_i) / dt), max(0, (hi_i - p_i) / dt)] for the TCP position p (base frame, m),
   so the TCP stops on the boundary and, if it is already outside, may move back in but not out.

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

from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import GRIPPER_CLOSED, GRIPPER_OPEN, TWIST_DIM, Observation, Robot

logger = logging.getLogger(__name__)

Vector3 = tuple[float, float, float]


class InvalidSafetyLimits(UserInputError):
    """A `SafetyLimits` field is out of range; the message names the field and the bad value."""


@dataclass(frozen=True)
class SafetyLimits:
    """Bounds on what reaches the robot. Speeds of the TCP; the box in the base frame.

    Attributes:
        max_linear_speed: TCP speed limit, m/s (> 0).
        max_angular_speed: angular speed limit, rad/s (> 0).
        workspace_min_base, workspace_max_base: corners of the box the TCP must stay in, m, base
            frame (table top at z = 0). The default box spans 0.15..0.85 m in front of the base,
            0.55 m to either side, and 0.01..0.75 m above the table: the fingertips reach about
            8 mm below the TCP, so the lower face keeps them just off the table top, while the
            front and side faces stay inside the arm's ~0.85 m reach and away from the base.
        command_timeout_s: deadman; a command older than this stops the robot, s (> 0).
    """

    max_linear_speed: float = 0.25
    max_angular_speed: float = 1.0
    workspace_min_base: Vector3 = (0.15, -0.55, 0.01)
    workspace_max_base: Vector3 = (0.85, 0.55, 0.75)
    command_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("max_linear_speed", "max_angular_speed", "command_timeout_s"):
            value = getattr(self, name)
            if not _is_real_number(value) or not math.isfinite(value) or value <= 0:
                raise InvalidSafetyLimits(f"SafetyLimits.{name} must be a positive finite number, got {value!r}")
        for name in ("workspace_min_base", "workspace_max_base"):
            value = getattr(self, name)
            corner = _as_real_vector(value, 3)
            if corner is None or not np.all(np.isfinite(corner)):
                raise InvalidSafetyLimits(f"SafetyLimits.{name} must be 3 finite numbers (x, y, z in metres), got {value!r}")
            object.__setattr__(self, name, tuple(float(c) for c in corner))
        lower, upper = self.workspace_lower_base, self.workspace_upper_base
        if np.any(lower >= upper):
            raise InvalidSafetyLimits(
                f"SafetyLimits.workspace_min_base {self.workspace_min_base} must be below workspace_max_base "
                f"{self.workspace_max_base} on every axis"
            )

    @property
    def workspace_lower_base(self) -> np.ndarray:
        """(3,) lower corner of the workspace box, m, base frame."""
        return np.array(self.workspace_min_base)

    @property
    def workspace_upper_base(self) -> np.ndarray:
        """(3,) upper corner of the workspace box, m, base frame."""
        return np.array(self.workspace_max_base)


@dataclass
class SafetyCounters:
    """What the filter did since construction (for session logs)."""

    commands: int = 0
    rejected: int = 0
    speed_clipped: int = 0
    workspace_clipped: int = 0
    deadman_stops: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def _is_real_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _as_real_vector(value: object, length: int) -> np.ndarray | None:
    """`value` as a float64 (length,) array if it is one of real numbers (not bool), else None."""
    try:
        array = np.asarray(value)
    except Exception:  # arbitrary objects may raise anything from __array__ / __len__
        return None
    if array.shape != (length,) or array.dtype.kind not in "iuf":
        return None
    if array.dtype == np.float64:
        return array.copy()
    with np.errstate(over="ignore"):  # e.g. a longdouble beyond float64's range becomes inf (and is rejected)
        return array.astype(np.float64)


def _validated(twist_base: object, gripper: object) -> tuple[np.ndarray, float] | str:
    """(twist (6,) float64, gripper float) if the command may reach the robot, else the reason it may not."""
    twist = _as_real_vector(twist_base, TWIST_DIM)
    if twist is None:
        return f"the twist must be 6 real numbers (vx, vy, vz m/s, wx, wy, wz rad/s), got {_short_repr(twist_base)}"
    if not np.isfinite(twist).all():
        return f"the twist has NaN or infinite entries: {twist.tolist()}"
    gripper_value = _as_gripper_value(gripper)
    if gripper_value is None or not GRIPPER_OPEN <= gripper_value <= GRIPPER_CLOSED:  # NaN fails this too
        return f"the gripper must be a number in [0, 1] (0 open, 1 closed), got {_short_repr(gripper)}"
    return twist, gripper_value


def _as_gripper_value(gripper: object) -> float | None:
    """`gripper` as a float if it is a real scalar (Python or numpy, bools as 0/1), else None."""
    if not isinstance(gripper, (numbers.Real, np.bool_)):
        return None
    try:
        return float(gripper)
    except (OverflowError, TypeError, ValueError):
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
        self._workspace_lower_base = self.limits.workspace_min_base
        self._workspace_upper_base = self.limits.workspace_max_base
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
        """Filter (twist_base, gripper) as the module docstring states and forward the result."""
        with self._lock:
            self._counters.commands += 1
            validated = _validated(twist_base, gripper)
            if isinstance(validated, str):
                self._counters.rejected += 1
                logger.error("rejected a robot command (%s); commanding zero velocity, gripper unchanged", validated)
                safe_twist, safe_gripper = np.zeros(TWIST_DIM), self._gripper
            else:
                twist, safe_gripper = validated
                safe_twist = self._limit(twist)
            self._forward(safe_twist, safe_gripper)
            self._last_command_time_s = self._clock()
            self._stopped_by_deadman = False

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
        position = np.asarray(self._robot.observe().ee_position_base, dtype=float).tolist()
        period_s = 1.0 / self._robot.control_rate_hz
        inside = [
            min(max(v, min(0.0, (lo - p) / period_s)), max(0.0, (hi - p) / period_s))
            for v, p, lo, hi in zip(linear, position, self._workspace_lower_base, self._workspace_upper_base)
        ]
        if inside != list(linear):
            self._counters.workspace_clipped += 1
        return np.array([*inside, *angular])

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
