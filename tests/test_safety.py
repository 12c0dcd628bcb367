"""SafetyFilter: speed and workspace limits, malformed commands, the deadman.

Most tests wrap `RecordingRobot`, a stand-in backend that only records what reaches it: the
properties here are about the filter's *output*, which a recorder observes exactly (a physics
backend would blur it). `test_wraps_the_real_sim_robot` wraps the real MuJoCo `SimRobot`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import Observation, Robot
from lilac_robot.robot.safety import InvalidSafetyLimits, SafetyFilter, SafetyLimits

LIMITS = SafetyLimits()
LOWER, UPPER = LIMITS.workspace_lower_base, LIMITS.workspace_upper_base
SAFE_INSIDE_BASE = (LOWER + UPPER) / 2


@dataclass
class RecordingRobot:
    """A stand-in backend: reports a settable TCP position and records every command it receives."""

    control_rate_hz: float = 10.0
    realtime: bool = False
    ee_position_base: np.ndarray = field(default_factory=lambda: SAFE_INSIDE_BASE.copy())
    received: list[tuple[np.ndarray, float]] = field(default_factory=list)
    arrived: threading.Event = field(default_factory=threading.Event)
    closed: int = 0

    def reset(self, seed: int | None = None) -> Observation:
        return self.observe()

    def observe(self) -> Observation:
        return Observation(0.0, np.zeros(7), np.zeros(7), self.ee_position_base.copy(), np.array([1.0, 0, 0, 0]), 0.08)

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        self.received.append((twist_base, gripper))
        self.arrived.set()

    def close(self) -> None:
        self.closed += 1


def assert_within_limits(robot: RecordingRobot, limits: SafetyLimits = LIMITS) -> None:
    """What reached the backend is a finite (6,) float twist inside every limit and a gripper in [0, 1]."""
    twist, gripper = robot.received[-1]
    assert isinstance(twist, np.ndarray) and twist.shape == (6,) and twist.dtype == np.float64
    assert np.all(np.isfinite(twist))
    assert np.linalg.norm(twist[:3]) <= limits.max_linear_speed * (1 + 1e-12)
    assert np.linalg.norm(twist[3:]) <= limits.max_angular_speed * (1 + 1e-12)
    assert type(gripper) is float and 0.0 <= gripper <= 1.0
    position, period_s = robot.ee_position_base, 1.0 / robot.control_rate_hz
    reached = position + twist[:3] * period_s
    lower, upper = limits.workspace_lower_base, limits.workspace_upper_base
    for axis in range(3):
        if position[axis] > upper[axis]:
            assert twist[axis] <= 0.0, "moved further out above the box"
        elif position[axis] < lower[axis]:
            assert twist[axis] >= 0.0, "moved further out below the box"
        else:
            assert lower[axis] - 1e-9 <= reached[axis] <= upper[axis] + 1e-9, "left the box within one period"


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)
any_twist = st.one_of(
    hnp.arrays(
        dtype=st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int8, np.uint16, np.bool_, np.complex128]),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=7),
    ),
    hnp.arrays(dtype=np.float64, shape=6, elements=finite_or_not),
    hnp.arrays(dtype=np.float64, shape=6, elements=st.floats(-1e300, 1e300)),
    st.lists(st.one_of(finite_or_not, st.integers(-(10**400), 10**400), st.text(max_size=2), st.none()), max_size=8),
    st.just(np.array([0.1, 0, 0, 0, 0, 0], dtype=object)),
    st.just(np.array(list("abcdef"))),
    st.none(),
    st.text(max_size=6),
    st.dictionaries(st.text(max_size=2), st.floats(), max_size=3),
)
any_gripper = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**400), 10**400),
    st.booleans(),
    st.sampled_from([0.0, 1.0, 0.5, np.float32(1.0), np.int64(0)]),
    st.none(),
    st.text(max_size=3),
    hnp.arrays(dtype=np.float64, shape=hnp.array_shapes(max_dims=2, max_side=3)),
)
any_position = hnp.arrays(dtype=np.float64, shape=3, elements=st.floats(-2.0, 2.0))


@settings(max_examples=400, deadline=None)
@given(twist=any_twist, gripper=any_gripper, position=any_position, rate=st.sampled_from([10.0, 100.0]))
def test_nothing_out_of_bounds_ever_reaches_the_backend(twist: object, gripper: object, position: np.ndarray, rate: float) -> None:
    robot = RecordingRobot(control_rate_hz=rate, ee_position_base=position)
    safety = SafetyFilter(robot)
    safety.command(twist, gripper)
    assert len(robot.received) == 1
    assert_within_limits(robot)


@settings(max_examples=100, deadline=None)
@given(
    linear=hnp.arrays(np.float64, 3, elements=st.floats(-0.14, 0.14)),
    angular=hnp.arrays(np.float64, 3, elements=st.floats(-0.57, 0.57)),
    gripper=st.sampled_from([0.0, 1.0]),
)
def test_safe_commands_pass_unchanged(linear: np.ndarray, angular: np.ndarray, gripper: float) -> None:
    robot = RecordingRobot()
    safety = SafetyFilter(robot)
    safety.command(np.concatenate([linear, angular]), gripper)
    np.testing.assert_array_equal(robot.received[-1][0], np.concatenate([linear, angular]))
    assert robot.received[-1][1] == gripper
    assert safety.counters.as_dict() == {"commands": 1, "rejected": 0, "speed_clipped": 0, "workspace_clipped": 0, "deadman_stops": 0}


@settings(max_examples=100, deadline=None)
@given(
    linear=hnp.arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)),
    angular=hnp.arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)),
)
def test_speed_is_scaled_down_keeping_direction(linear: np.ndarray, angular: np.ndarray) -> None:
    robot = RecordingRobot(control_rate_hz=1000.0)  # the box is > 0.25 m/s * 1 ms from the centre
    SafetyFilter(robot).command(np.concatenate([linear, angular]), 0.0)
    sent = robot.received[-1][0]
    for requested, forwarded, limit in ((linear, sent[:3], 0.25), (angular, sent[3:], 1.0)):
        if np.linalg.norm(requested) <= limit:
            np.testing.assert_array_equal(forwarded, requested)
        else:
            assert np.linalg.norm(forwarded) == pytest.approx(limit, rel=1e-12)
            np.testing.assert_allclose(forwarded, requested / np.linalg.norm(requested) * limit, rtol=1e-9, atol=1e-15)


def test_workspace_stops_the_tcp_on_the_boundary() -> None:
    near_front_wall = SAFE_INSIDE_BASE.copy()
    near_front_wall[0] = UPPER[0] - 0.01
    robot = RecordingRobot(control_rate_hz=10.0, ee_position_base=near_front_wall)
    safety = SafetyFilter(robot)
    safety.command(np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.3]), 1.0)
    np.testing.assert_allclose(robot.received[-1][0], [0.1, 0.1, 0.0, 0.0, 0.0, 0.3])  # 1 cm in 0.1 s
    safety.command(np.array([-0.2, 0.0, 0.0, 0.0, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(robot.received[-1][0], [-0.2, 0, 0, 0, 0, 0])  # away from the wall: untouched
    assert safety.counters.workspace_clipped == 1


def test_outside_the_box_the_tcp_may_return_but_not_leave_further() -> None:
    below_table = SAFE_INSIDE_BASE.copy()
    below_table[2] = LOWER[2] - 0.05
    robot = RecordingRobot(ee_position_base=below_table)
    safety = SafetyFilter(robot)
    safety.command(np.array([0.0, 0.0, -0.1, 0, 0, 0]), 0.0)
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    safety.command(np.array([0.0, 0.0, 0.1, 0, 0, 0]), 0.0)
    np.testing.assert_array_equal(robot.received[-1][0], [0, 0, 0.1, 0, 0, 0])


@pytest.mark.parametrize(
    ("twist", "gripper"),
    [
        ([0.1, 0, 0, 0, 0, np.nan], 1.0),
        (np.full(6, np.inf), 1.0),
        (np.zeros(5), 1.0),
        (np.zeros((1, 6)), 1.0),
        (np.zeros(6, dtype=np.complex128), 1.0),
        (np.array([0.1, 0, 0, 0, 0, 0], dtype=object), 1.0),
        ("fast", 1.0),
        ([0.1, 0, 0, 0, 0, 0], float("nan")),
        ([0.1, 0, 0, 0, 0, 0], 2.0),
        ([0.1, 0, 0, 0, 0, 0], "closed"),
        ([0.1, 0, 0, 0, 0, 0], None),
    ],
)
def test_malformed_command_becomes_zero_velocity_with_one_logged_error(twist: object, gripper: object, caplog: pytest.LogCaptureFixture) -> None:
    robot = RecordingRobot()
    safety = SafetyFilter(robot)
    safety.command(np.array([0.05, 0, 0, 0, 0, 0]), 1.0)  # a good command first: the gripper is closed
    with caplog.at_level(logging.ERROR, logger="lilac_robot.robot.safety"):
        safety.command(twist, gripper)
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    assert robot.received[-1][1] == 1.0, "a bad command must leave the gripper as it was"
    errors = [record for record in caplog.records if record.levelno == logging.ERROR]
    assert len(errors) == 1 and "rejected a robot command" in errors[0].getMessage()
    assert safety.counters.rejected == 1 and safety.counters.commands == 2


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_deadman_stops_a_stale_command_once() -> None:
    clock = FakeClock()
    robot = RecordingRobot()
    safety = SafetyFilter(robot, SafetyLimits(command_timeout_s=0.5), clock=clock)
    assert not safety.check_deadman()  # nothing commanded yet: nothing to stop
    safety.command(np.array([0.1, 0, 0, 0, 0, 0]), 1.0)
    clock.now_s += 0.4
    assert not safety.check_deadman() and len(robot.received) == 1
    clock.now_s += 0.2
    assert safety.check_deadman()
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    assert robot.received[-1][1] == 1.0
    clock.now_s += 5.0
    assert not safety.check_deadman() and len(robot.received) == 2  # stopped once, not every check
    safety.command(np.array([0.1, 0, 0, 0, 0, 0]), 1.0)
    clock.now_s += 0.6
    assert safety.check_deadman()
    assert safety.counters.deadman_stops == 2


def test_watchdog_thread_stops_a_realtime_backend() -> None:
    robot = RecordingRobot(realtime=True)
    safety = SafetyFilter(robot, SafetyLimits(command_timeout_s=0.05))
    try:
        safety.command(np.array([0.1, 0, 0, 0, 0, 0]), 0.0)
        robot.arrived.clear()
        sent_at = time.monotonic()
        assert robot.arrived.wait(timeout=2.0), "the watchdog never stopped the robot"
        assert time.monotonic() - sent_at >= 0.05
        np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
        assert safety.counters.deadman_stops == 1
    finally:
        safety.close()
        safety.close()
    assert robot.closed == 2


def test_filter_is_a_robot_and_forwards_rate_and_realtime() -> None:
    safety = SafetyFilter(RecordingRobot(control_rate_hz=100.0))
    assert isinstance(safety, Robot)
    assert safety.control_rate_hz == 100.0 and safety.realtime is False


@pytest.mark.parametrize(
    ("field_values", "named"),
    [
        ({"max_linear_speed": -0.1}, "max_linear_speed"),
        ({"max_angular_speed": float("nan")}, "max_angular_speed"),
        ({"command_timeout_s": 0}, "command_timeout_s"),
        ({"max_linear_speed": "fast"}, "max_linear_speed"),
        ({"workspace_min_base": (0.0, 0.0)}, "workspace_min_base"),
        ({"workspace_max_base": (1.0, np.inf, 1.0)}, "workspace_max_base"),
        ({"workspace_min_base": (0.5, -0.5, 0.0), "workspace_max_base": (0.4, 0.5, 0.5)}, "workspace_min_base"),
    ],
)
def test_invalid_limits_are_refused_naming_the_field(field_values: dict[str, object], named: str) -> None:
    with pytest.raises(InvalidSafetyLimits, match=named) as raised:
        SafetyLimits(**field_values)  # type: ignore[arg-type]
    assert isinstance(raised.value, UserInputError)


def test_wraps_the_real_sim_robot() -> None:
    sim = pytest.importorskip("lilac_robot.robot.sim", reason="SimRobot (robot/sim.py) is not written yet")
    robot = sim.SimRobot(world=None, control_rate_hz=10.0)
    start = robot.reset(0).ee_position_base
    box_upper = start + np.array([0.05, 0.2, 0.2])
    limits = SafetyLimits(workspace_min_base=tuple(start - 0.2), workspace_max_base=tuple(box_upper))
    safety = SafetyFilter(robot, limits)
    try:
        previous = start
        for _ in range(15):  # asks for 1 m/s forward: filtered to 0.25 m/s, then stopped at the wall
            safety.command(np.array([1.0, 0, 0, 0, 0, 0]), 0.0)
            position = safety.observe().ee_position_base
            assert np.linalg.norm(position - previous) <= 0.25 * 0.1 * 1.2
            previous = position
        assert box_upper[0] - 0.01 <= previous[0] <= box_upper[0] + 0.005
        safety.command(np.array([np.nan] * 6), 0.0)
        safety.command(np.zeros(6), 0.0)
        assert np.linalg.norm(safety.observe().ee_position_base - previous) < 0.01
    finally:
        safety.close()
