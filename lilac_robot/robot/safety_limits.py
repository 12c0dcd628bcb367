# Exercised by tests/test_safety.py, tests/test_safety_geometry.py
"""`SafetyLimits`: what the safety filter lets reach a robot (speeds, the workspace box, its margin,
the deadman, the joint speeds and range margin of joint-velocity commands), checked when built (`InvalidSafetyLimits`), and the real-number tests the filter
shares. Metres, seconds, radians; the box is in the base frame, the table top at z = 0.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.robot.flange_geometry import flange_geometry_points_tcp

Vector3 = tuple[float, float, float]


class InvalidSafetyLimits(UserInputError):
    """A `SafetyLimits` field is out of range; the message names the field and the bad value."""


@dataclass(frozen=True)
class SafetyLimits:
    """Bounds on what reaches the robot. Speeds of the TCP; the box in the base frame.

    Attributes:
        max_linear_speed: TCP speed limit, m/s (> 0).
        max_angular_speed: angular speed limit, rad/s (> 0).
        workspace_min_base, workspace_max_base: corners of the box the hand, fingers and link 7
            must stay in, m, base frame (table top at z = 0). The default box's lower face is the
            table top; its other faces are those of the box the TCP was held in before the hand's
            geometry was (0.15..0.85 m in front of the base, 0.55 m to either side, up to 0.75 m
            above the table) pushed out by the geometry's reach about the TCP with the hand
            pointing down (4.4 cm forward and back, 10.4 cm sideways, 16 cm up; rounded), so a hand
            pointing down reaches about as far as the TCP did: inside the arm's ~0.85 m reach and
            clear of the base.
        geometry_margin_m: how far inside the box the filter aims the geometry, m (>= 0): the
            arm's tracking overshoot past a commanded stop must stay below it.
        command_timeout_s: deadman; a command older than this stops the robot, s (> 0).
        max_joint_speed_fraction: joint-velocity commands keep every joint below this fraction
            (0, 1] of the FR3's datasheet speed (`kinematics.JOINT_SPEED_LIMITS_RAD_S`).
        joint_limit_margin_rad: how far inside the FR3's joint range joint-velocity commands aim
            the joints, rad (>= 0).
    """

    max_linear_speed: float = 0.25
    max_angular_speed: float = 1.0
    workspace_min_base: Vector3 = (0.10, -0.66, 0.0)
    workspace_max_base: Vector3 = (0.90, 0.66, 0.91)
    geometry_margin_m: float = 0.003
    command_timeout_s: float = 0.5
    max_joint_speed_fraction: float = 1.0
    joint_limit_margin_rad: float = 0.005

    def __post_init__(self) -> None:
        for name in ("max_linear_speed", "max_angular_speed", "command_timeout_s"):
            value = getattr(self, name)
            if not is_real_number(value) or not math.isfinite(value) or value <= 0:
                raise InvalidSafetyLimits(f"SafetyLimits.{name} must be a positive finite number, got {value!r}")
        for name in ("workspace_min_base", "workspace_max_base"):
            value = getattr(self, name)
            corner = as_real_vector(value, 3)
            if corner is None or not np.all(np.isfinite(corner)):
                raise InvalidSafetyLimits(f"SafetyLimits.{name} must be 3 finite numbers (x, y, z in metres), got {value!r}")
            object.__setattr__(self, name, tuple(float(c) for c in corner))
        lower, upper = self.workspace_lower_base, self.workspace_upper_base
        if np.any(lower >= upper):
            raise InvalidSafetyLimits(
                f"SafetyLimits.workspace_min_base {self.workspace_min_base} must be below workspace_max_base "
                f"{self.workspace_max_base} on every axis"
            )
        fraction = self.max_joint_speed_fraction
        if not is_real_number(fraction) or not 0 < fraction <= 1:
            raise InvalidSafetyLimits(f"SafetyLimits.max_joint_speed_fraction must be a number in (0, 1], got {fraction!r}")
        joint_margin = self.joint_limit_margin_rad
        if not is_real_number(joint_margin) or not 0 <= joint_margin < 0.1:
            raise InvalidSafetyLimits(f"SafetyLimits.joint_limit_margin_rad must be a number of radians in [0, 0.1), got {joint_margin!r}")
        margin = self.geometry_margin_m
        if not is_real_number(margin) or not math.isfinite(margin) or margin < 0:
            raise InvalidSafetyLimits(f"SafetyLimits.geometry_margin_m must be a non-negative finite number of metres, got {margin!r}")
        if np.any(upper - lower <= 2 * margin):
            raise InvalidSafetyLimits(f"SafetyLimits.geometry_margin_m {margin!r} leaves no room inside the workspace box on some axis")

    @property
    def workspace_lower_base(self) -> np.ndarray:
        """(3,) lower corner of the workspace box, m, base frame."""
        return np.array(self.workspace_min_base)

    @property
    def workspace_upper_base(self) -> np.ndarray:
        """(3,) upper corner of the workspace box, m, base frame."""
        return np.array(self.workspace_max_base)

    def tcp_bounds_base(self, tcp_rotation_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners, m, base frame, of where the TCP may be with the hand held at
        `tcp_rotation_base` (3, 3): the box shrunk by the margin and by the geometry's extent,
        lo + m - low(R) .. hi - m - high(R) (empty on an axis where lower > upper)."""
        low, high = geometry_extent_base(tcp_rotation_base)
        margin = self.geometry_margin_m
        return self.workspace_lower_base + margin - low, self.workspace_upper_base - margin - high


def geometry_extent_base(tcp_rotation_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (3,) each, m: the flange-carried geometry's extent about the TCP along each base
    axis with the TCP frame at `tcp_rotation_base`, low_i = min_k (R P_k)_i, high_i = max_k (R P_k)_i."""
    offsets = flange_geometry_points_tcp() @ np.asarray(tcp_rotation_base, dtype=float).T
    return offsets.min(axis=0), offsets.max(axis=0)


def is_real_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def as_real_vector(value: object, length: int) -> np.ndarray | None:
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
