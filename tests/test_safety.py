"""SafetyFilter: speed and workspace limits, malformed commands, failures, the deadman.

Most tests wrap `RecordingRobot`, a stand-in backend that only records what reaches it: the
properties here are about the filter's *output*, which a recorder observes exactly (a physics
backend would blur it). `test_wraps_the_real_sim_robot` wraps the real MuJoCo `SimRobot`; the
hand's geometry against the workspace box, in maths and in MuJoCo, is `test_safety_geometry.py`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from lilac_robot.errors import RobotFault, UserInputError
from lilac_robot.robot.base import Observation, Robot
from lilac_robot.robot.flange_geometry import WRIST_LINKS, flange_geometry_points_tcp, wrist_geometry_points_link
from lilac_robot.robot.kinematics import (
    FLANGE_TO_TCP,
    JOINT_LOWER_LIMITS_RAD,
    JOINT_UPPER_LIMITS_RAD,
    link_transforms,
    tcp_pose,
    tcp_transform,
)
from lilac_robot.world.arm import HOME_JOINT_POSITIONS
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import InvalidSafetyLimits, SafetyLimits, geometry_extent_base
from lilac_robot.robot.workspace_guard import BRAKING_DECELERATION_MPS2, WorkspaceGuard, braking_room, closing_fraction, face_room

LIMITS = SafetyLimits()
HOME_TCP = tcp_transform(HOME_JOINT_POSITIONS)


def limits_around_home(**faces: float) -> SafetyLimits:
    """The default limits with the box's faces set `faces` metres beyond the home pose's geometry
    plus the margin (keys x_lo, x_hi, y_lo, y_hi, z_lo, z_hi; missing ones stay far away)."""
    low, high = geometry_extent_base(HOME_TCP[:3, :3])
    margin = LIMITS.geometry_margin_m
    lower = HOME_TCP[:3, 3] + low - margin - np.array([faces.get(k, 1.0) for k in ("x_lo", "y_lo", "z_lo")])
    upper = HOME_TCP[:3, 3] + high + margin + np.array([faces.get(k, 1.0) for k in ("x_hi", "y_hi", "z_hi")])
    return SafetyLimits(workspace_min_base=tuple(lower), workspace_max_base=tuple(upper))


@dataclass
class RecordingRobot:
    """A stand-in backend: reports settable joint positions (TCP pose by the analytic FK) and
    records every command it receives."""

    control_rate_hz: float = 10.0
    realtime: bool = False
    joint_positions: np.ndarray = field(default_factory=lambda: HOME_JOINT_POSITIONS.copy())
    reference_joint_positions: np.ndarray | None = None
    received: list[tuple[np.ndarray, float]] = field(default_factory=list)
    arrived: threading.Event = field(default_factory=threading.Event)
    closed: int = 0

    def reset(self, seed: int | None = None) -> Observation:
        return self.observe()

    def observe(self) -> Observation:
        position, quat = tcp_pose(self.joint_positions)
        return Observation(
            0.0, self.joint_positions.copy(), np.zeros(7), position, quat, 0.08, reference_joint_positions=self.reference_joint_positions
        )

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        self.received.append((twist_base, gripper))
        self.arrived.set()

    def close(self) -> None:
        self.closed += 1


def flange_points_base(tcp: np.ndarray) -> np.ndarray:
    """(N, 3) the flange geometry's hull points at TCP pose `tcp` (4, 4), base frame."""
    return tcp[:3, 3] + flange_geometry_points_tcp() @ tcp[:3, :3].T


def predicted_pose(tcp: np.ndarray, twist: np.ndarray, period_s: float) -> np.ndarray:
    """T_base_tcp after holding `twist` for `period_s` (rotation by scipy, independently of the filter)."""
    after = np.eye(4)
    after[:3, 3] = tcp[:3, 3] + twist[:3] * period_s
    after[:3, :3] = Rotation.from_rotvec(twist[3:] * period_s).as_matrix() @ tcp[:3, :3]
    return after


def wrist_points_base(q: np.ndarray) -> np.ndarray:
    """(M, 3) the wrist links' hull points at joint positions `q`, base frame."""
    frames = link_transforms(q)
    return np.vstack(
        [frames[link - 1, :3, 3] + points @ frames[link - 1, :3, :3].T for link, points in zip(WRIST_LINKS, wrist_geometry_points_link())]
    )


Bounds = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]


def extreme_bounds(robot: RecordingRobot, limits: SafetyLimits) -> list[Bounds]:
    """Per configuration the filter must respect (measured, then the servo reference): the flange
    geometry's lowest and highest points now and how low / high each may end this period, then the
    wrist links' lowest height now and how low it may end (the wrist is kept above the floor only):
    inside the shrunk box each stays inside, outside it gets no further out, and it closes at most
    `face_room(d, T)` of its distance d to a face in one period T."""
    inner_lower = limits.workspace_lower_base + limits.geometry_margin_m
    inner_upper = limits.workspace_upper_base - limits.geometry_margin_m
    period_s = 1.0 / robot.control_rate_hz
    bounds = []
    for q in configurations(robot):
        now = flange_points_base(tcp_transform(q))
        low, high = now.min(axis=0), now.max(axis=0)
        wrist_low = float(wrist_points_base(q)[:, 2].min())
        bounds.append(
            (
                low, high, low - face_room(np.maximum(0.0, low - inner_lower), period_s),
                high + face_room(np.maximum(0.0, inner_upper - high), period_s),
                wrist_low, wrist_low - float(face_room(np.array(max(0.0, wrist_low - inner_lower[2])), period_s)),
            )
        )  # fmt: skip
    return bounds


def configurations(robot: RecordingRobot) -> list[np.ndarray]:
    """The joint configurations the filter bounds: the measured one, then the servo reference's."""
    return [robot.joint_positions] + ([] if robot.reference_joint_positions is None else [robot.reference_joint_positions])


def geometry_after(robot: RecordingRobot, q: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The flange geometry's lowest and highest points and the wrist's lowest height after holding
    `twist` for one period from `q` (the wrist turning rigidly with the TCP, as the filter predicts it)."""
    tcp = tcp_transform(q)
    after = predicted_pose(tcp, twist, 1.0 / robot.control_rate_hz)
    then = flange_points_base(after)
    turn = after[:3, :3] @ tcp[:3, :3].T
    wrist = after[:3, 3] + (wrist_points_base(q) - tcp[:3, 3]) @ turn.T
    return then.min(axis=0), then.max(axis=0), float(wrist[:, 2].min())


def admissible(robot: RecordingRobot, twist: np.ndarray, limits: SafetyLimits, slack_m: float = 1e-9) -> bool:
    """Whether `twist` keeps the geometry within `extreme_bounds` (widened by `slack_m`) from every configuration."""
    for q, (_, _, lowest, highest, _, wrist_lowest) in zip(configurations(robot), extreme_bounds(robot, limits)):
        low, high, wrist_low = geometry_after(robot, q, twist)
        if np.any(low < lowest - slack_m) or np.any(high > highest + slack_m) or wrist_low < wrist_lowest - slack_m:
            return False
    return True


def assert_within_limits(robot: RecordingRobot, limits: SafetyLimits = LIMITS) -> None:
    """What reached the backend is a finite (6,) float twist inside every limit and a gripper in [0, 1],
    and it keeps the flange geometry within `extreme_bounds`."""
    twist, gripper = robot.received[-1]
    assert isinstance(twist, np.ndarray) and twist.shape == (6,) and twist.dtype == np.float64
    assert np.all(np.isfinite(twist))
    assert np.linalg.norm(twist[:3]) <= limits.max_linear_speed * (1 + 1e-12)
    assert np.linalg.norm(twist[3:]) <= limits.max_angular_speed * (1 + 1e-12)
    assert type(gripper) is float and 0.0 <= gripper <= 1.0
    assert admissible(robot, twist, limits), "the geometry would leave the box, or leave it further, or close on a face too fast"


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
any_configuration = st.tuples(*(st.floats(lo, hi) for lo, hi in zip(JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD))).map(np.array)


@settings(max_examples=400, deadline=None)
@given(
    twist=any_twist, gripper=any_gripper, configuration=any_configuration,
    reference=st.none() | any_configuration, rate=st.sampled_from([10.0, 100.0]),
)  # fmt: skip
def test_nothing_out_of_bounds_ever_reaches_the_backend(
    twist: object, gripper: object, configuration: np.ndarray, reference: np.ndarray | None, rate: float
) -> None:
    robot = RecordingRobot(control_rate_hz=rate, joint_positions=configuration, reference_joint_positions=reference)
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
    assert safety.counters.as_dict() == {
        "commands": 1,
        "rejected": 0,
        "speed_clipped": 0,
        "workspace_clipped": 0,
        "deadman_stops": 0,
        "joint_limit_clipped": 0,
    }


@settings(max_examples=100, deadline=None)
@given(
    linear=hnp.arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)),
    angular=hnp.arrays(np.float64, 3, elements=st.floats(-1e6, 1e6)),
)
@example(linear=np.array([-1.0, 0.0, 0.0]), angular=np.array([0.0, -1.0, 0.0]))  # braked by the default box's back face
def test_speed_is_scaled_down_keeping_direction(linear: np.ndarray, angular: np.ndarray) -> None:
    # A box 5 m away on every side: no workspace bound (not even braking at 0.5 m/s^2 from 1 m/s,
    # which the default box's faces 0.15-0.2 m from the hand can impose on a turning hand) shortens the twist.
    limits = SafetyLimits(workspace_min_base=(-5.0, -5.0, -5.0), workspace_max_base=(5.0, 5.0, 5.0))
    robot = RecordingRobot(control_rate_hz=1000.0)
    SafetyFilter(robot, limits).command(np.concatenate([linear, angular]), 0.0)
    sent = robot.received[-1][0]
    for requested, forwarded, limit in ((linear, sent[:3], 0.25), (angular, sent[3:], 1.0)):
        if np.linalg.norm(requested) <= limit:
            np.testing.assert_array_equal(forwarded, requested)
        else:
            assert np.linalg.norm(forwarded) == pytest.approx(limit, rel=1e-12)
            np.testing.assert_allclose(forwarded, requested / np.linalg.norm(requested) * limit, rtol=1e-9, atol=1e-15)


def _speed_limited(twist: np.ndarray) -> np.ndarray:
    linear, angular = twist[:3], twist[3:]
    linear = linear * min(1.0, LIMITS.max_linear_speed / max(np.linalg.norm(linear), 1e-300))
    angular = angular * min(1.0, LIMITS.max_angular_speed / max(np.linalg.norm(angular), 1e-300))
    return np.concatenate([linear, angular])


wrist = st.tuples(*(st.floats(-0.4, 0.4) for _ in range(4)), *(st.floats(-1.2, 1.2) for _ in range(3))).map(np.array)
face_distances = st.tuples(*(st.floats(-0.01, 0.04) for _ in range(6)))


@settings(max_examples=300, deadline=None)
@given(
    offset=wrist, faces=face_distances, rate=st.sampled_from([10.0, 100.0]),
    linear=hnp.arrays(np.float64, 3, elements=st.floats(-0.4, 0.4)), angular=hnp.arrays(np.float64, 3, elements=st.floats(-1.5, 1.5)),
    reference_offset=st.none() | hnp.arrays(np.float64, 7, elements=st.floats(-0.03, 0.03)),
)  # fmt: skip
def test_tilted_and_twisted_hand_near_the_faces(
    offset: np.ndarray, faces: tuple[float, ...], rate: float, linear: np.ndarray, angular: np.ndarray, reference_offset: np.ndarray | None
) -> None:
    """The hand tilted and twisted (wrist joints up to 1.2 rad from home, the arm's up to 0.4),
    each face of the shrunk box from 1 cm inside the geometry (already out) to 4 cm clear of it,
    the servo reference up to 0.03 rad per joint off the measured joints: what passes keeps the geometry
    in, a twist that already does passes unchanged, and a changed one is only shortened (each
    linear axis towards zero, the rotation scaled), with a clipped axis stopped on its bound."""
    q = np.clip(HOME_JOINT_POSITIONS + offset, JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD)
    reference = None if reference_offset is None else np.clip(q + reference_offset, JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD)
    tcp = tcp_transform(q)
    low, high = geometry_extent_base(tcp[:3, :3])
    margin = LIMITS.geometry_margin_m
    lower = tcp[:3, 3] + low - margin - np.array(faces[:3])
    upper = tcp[:3, 3] + high + margin + np.array(faces[3:])
    limits = SafetyLimits(workspace_min_base=tuple(lower), workspace_max_base=tuple(upper))
    robot = RecordingRobot(control_rate_hz=rate, joint_positions=q, reference_joint_positions=reference)
    SafetyFilter(robot, limits).command(np.concatenate([linear, angular]), 0.0)
    sent = robot.received[-1][0]
    assert_within_limits(robot, limits)
    wanted = _speed_limited(np.concatenate([linear, angular]))  # equal to the filter's to rounding
    if admissible(robot, wanted, limits, slack_m=-1e-9):  # inside its bounds with room to spare
        np.testing.assert_allclose(sent, wanted, rtol=1e-12, atol=1e-15)
        return
    assert np.all(np.minimum(0.0, wanted[:3]) - 1e-12 <= sent[:3]) and np.all(sent[:3] <= np.maximum(0.0, wanted[:3]) + 1e-12)
    scale = float(sent[3:] @ wanted[3:]) / max(float(wanted[3:] @ wanted[3:]), 1e-300)
    assert -1e-12 <= scale <= 1.0 + 1e-12
    np.testing.assert_allclose(sent[3:], scale * wanted[3:], atol=1e-12)
    for axis in np.flatnonzero(np.abs(sent[:3] - wanted[:3]) > 1e-12):  # a clipped axis ends on the bound of some configuration
        gaps = []
        for configuration, (_, _, lowest, highest, _, wrist_lowest) in zip(configurations(robot), extreme_bounds(robot, limits)):
            after_low, after_high, wrist_low = geometry_after(robot, configuration, sent)
            gaps += [after_low[axis] - lowest[axis], highest[axis] - after_high[axis]] + ([wrist_low - wrist_lowest] if axis == 2 else [])
        assert min(gaps) < 1e-9, f"axis {axis} was clipped short of every bound"


@pytest.mark.parametrize("period_s", [0.1, 0.05, 0.01])
def test_the_braking_room_lets_the_approach_stop_at_the_face_and_slow_by_at_most_a_t_per_period(period_s: float) -> None:
    """s = braking_room(d): from speed s / T the geometry stops within d - s at the planned
    deceleration a, (s / T)^2 / (2 a) = d - s; along a braked approach (d -> d - s each period)
    the speed drops by at most a T per period; near the face the exponential closing is tighter."""
    a = BRAKING_DECELERATION_MPS2
    distances = np.linspace(0.0, 0.2, 401)
    room = braking_room(distances, period_s)
    np.testing.assert_allclose((room / period_s) ** 2 / (2 * a), distances - room, atol=1e-12)
    assert np.all((room >= 0.0) & (room <= distances))
    d, speeds = 0.2, []
    while d > 1e-4:
        s = float(braking_room(np.array(d), period_s))
        speeds.append(s / period_s)
        d -= s
    assert max(-np.diff(speeds)) <= a * period_s * (1 + 1e-9)
    near = np.array([0.001, 0.005])
    np.testing.assert_array_equal(face_room(near, period_s), closing_fraction(period_s) * near)


@settings(max_examples=300, deadline=None)
@given(
    offset=wrist, faces=st.tuples(*(st.floats(0.0, 0.3) for _ in range(6))), rate=st.sampled_from([10.0, 100.0]),
    linear=hnp.arrays(np.float64, 3, elements=st.floats(-0.25, 0.25)), angular=hnp.arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)),
)  # fmt: skip
def test_the_guards_shortcut_skips_only_twists_the_bounds_would_pass(
    offset: np.ndarray, faces: tuple[float, ...], rate: float, linear: np.ndarray, angular: np.ndarray
) -> None:
    """`WorkspaceGuard.limit` skips its bounds when every point is farther from every face than
    the distance at which the room could bind; wherever it does, computing the bounds passes the
    twist too (faces 0-30 cm from the geometry: the band where the shortcut used to skip a binding
    exponential closing or braking bound)."""
    q = np.clip(HOME_JOINT_POSITIONS + offset, JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD)
    tcp = tcp_transform(q)
    low, high = geometry_extent_base(tcp[:3, :3])
    margin = LIMITS.geometry_margin_m
    lower = tcp[:3, 3] + low - margin - np.array(faces[:3])
    upper = tcp[:3, 3] + high + margin + np.array(faces[3:])
    guard = WorkspaceGuard(SafetyLimits(workspace_min_base=tuple(lower), workspace_max_base=tuple(upper)))
    frames = link_transforms(q[None, :])
    poses, wrist_frames = frames[:, -1] @ FLANGE_TO_TCP, frames[:, [link - 1 for link in WRIST_LINKS]]
    period_s = 1.0 / rate
    speed, turn_rad = float(np.linalg.norm(linear)), float(np.linalg.norm(angular)) * period_s
    if guard._far_from_every_face(poses[:, :3, 3], wrist_frames, speed, turn_rad, period_s):
        guard._far_from_every_face = lambda *args: False  # the full computation, for this guard only
        assert guard.limit(poses, wrist_frames, linear, angular, period_s) is None


def test_workspace_stops_the_geometry_on_the_boundary() -> None:
    robot = RecordingRobot(control_rate_hz=10.0)
    safety = SafetyFilter(robot, limits_around_home(x_hi=0.01))  # the hand's front 1 cm short of the shrunk box's face
    safety.command(np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(robot.received[-1][0], [face_room(np.array(0.01), 0.1) / 0.1, 0.1, 0.0, 0.0, 0.0, 0.0])  # 1 cm in 0.1 s
    safety.command(np.array([-0.2, 0.0, 0.0, 0.0, 0.0, 0.0]), 1.0)
    np.testing.assert_allclose(robot.received[-1][0], [-0.2, 0, 0, 0, 0, 0])  # away from the wall: untouched
    assert safety.counters.workspace_clipped == 1


def test_outside_the_box_the_geometry_may_return_but_not_leave_further() -> None:
    robot = RecordingRobot()
    safety = SafetyFilter(robot, limits_around_home(z_lo=-0.05))  # the fingertips 5 cm below the shrunk box's floor
    safety.command(np.array([0.0, 0.0, -0.1, 0, 0, 0]), 0.0)
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    safety.command(np.array([0.0, 0.0, 0.1, 0, 0, 0]), 0.0)
    np.testing.assert_array_equal(robot.received[-1][0], [0, 0, 0.1, 0, 0, 0])
    safety.command(np.array([0.05, -0.05, -0.1, 0, 0, 0]), 0.0)  # sideways is fine, down is not
    np.testing.assert_array_equal(robot.received[-1][0], [0.05, -0.05, 0, 0, 0, 0])


def test_a_rotation_that_would_swing_the_hand_out_is_slowed_and_one_that_swings_it_back_is_not() -> None:
    robot = RecordingRobot()
    safety = SafetyFilter(robot, limits_around_home(z_lo=0.002))  # the fingertips 2 mm above the shrunk box's floor
    roll = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # 0.1 rad in a period: the fingertips' outer edge would dip 5.4 mm
    safety.command(roll, 0.0)
    sent = robot.received[-1][0]
    assert 0.0 < sent[3] < 1.0 and np.all(sent[[0, 1, 2, 4, 5]] == 0.0)
    assert_within_limits(robot, safety.limits)
    robot.joint_positions = HOME_JOINT_POSITIONS.copy()
    lowered = SafetyFilter(robot, limits_around_home(z_lo=-0.01))  # already 1 cm below: a roll would dip further
    lowered.command(roll, 0.0)
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    lowered.command(np.array([0.0, 0.0, 0.06, 1.0, 0.0, 0.0]), 0.0)  # rising 6 mm while rolling 0.1 rad keeps the lowest point up
    np.testing.assert_array_equal(robot.received[-1][0], [0.0, 0.0, 0.06, 1.0, 0.0, 0.0])


def test_the_servo_reference_is_bounded_too() -> None:
    """Contact can hold the arm 2 cm behind its reference: the reference, not only the arm, must stop at the face."""
    reference = HOME_JOINT_POSITIONS.copy()
    reference[3] -= 0.04  # the reference has the hand about 2 cm lower than the measured arm
    robot = RecordingRobot(reference_joint_positions=reference)
    measured_lowest = flange_points_base(tcp_transform(robot.joint_positions))[:, 2].min()
    reference_lowest = flange_points_base(tcp_transform(reference))[:, 2].min()
    assert measured_lowest - reference_lowest > 0.015
    safety = SafetyFilter(robot, limits_around_home(z_lo=0.02))
    safety.command(np.array([0.0, 0.0, -0.25, 0, 0, 0]), 0.0)
    sent = robot.received[-1][0]
    inner_floor = safety.limits.workspace_min_base[2] + safety.limits.geometry_margin_m
    assert reference_lowest + sent[2] * 0.1 == pytest.approx(
        reference_lowest - face_room(np.array(reference_lowest - inner_floor), 0.1), abs=1e-9
    )
    assert_within_limits(robot, safety.limits)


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
def test_malformed_command_becomes_zero_velocity_with_one_logged_error(
    twist: object, gripper: object, caplog: pytest.LogCaptureFixture
) -> None:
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
    from lilac_robot.robot.sim import SimRobot

    robot = SimRobot(world=None, control_rate_hz=10.0)
    start = robot.reset(0).ee_position_base
    limits = limits_around_home(x_lo=0.2, y_lo=0.2, z_lo=0.2, x_hi=0.05, y_hi=0.2, z_hi=0.2)
    front_face = limits.workspace_max_base[0]
    safety = SafetyFilter(robot, limits)
    try:
        previous = start
        for _ in range(15):  # asks for 1 m/s forward: filtered to 0.25 m/s, then stopped at the wall
            safety.command(np.array([1.0, 0, 0, 0, 0, 0]), 0.0)
            position = safety.observe().ee_position_base
            assert np.linalg.norm(position - previous) <= 0.25 * 0.1 * 1.2
            previous = position
        hand_front = flange_points_base(tcp_transform(robot.world.arm_joint_positions()))[:, 0].max()
        assert front_face - limits.geometry_margin_m - 0.005 <= hand_front <= front_face
        safety.command(np.array([np.nan] * 6), 0.0)
        safety.command(np.zeros(6), 0.0)
        assert np.linalg.norm(safety.observe().ee_position_base - previous) < 0.01
    finally:
        safety.close()


class RaisingFloat(float):
    """A real number (a float subclass) whose conversion to float raises."""

    def __float__(self) -> float:
        raise RuntimeError("no float for you")


def test_a_gripper_whose_float_conversion_raises_is_rejected_and_stops_the_robot(caplog: pytest.LogCaptureFixture) -> None:
    robot = RecordingRobot()
    safety = SafetyFilter(robot)
    safety.command(np.array([0.2, 0, 0, 0, 0, 0]), 1.0)
    with caplog.at_level(logging.ERROR, logger="lilac_robot.robot.safety"):
        safety.command(np.array([0.2, 0, 0, 0, 0, 0]), RaisingFloat(0.5))
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    assert robot.received[-1][1] == 1.0
    assert safety.counters.rejected == 1 and "rejected a robot command" in caplog.text


@dataclass
class FailingRobot(RecordingRobot):
    """A stand-in backend whose `observe` fails (or reports NaN joints) once `fail` is set."""

    fail: str | None = None

    def observe(self) -> Observation:
        if self.fail == "raise":
            raise OSError("lost the connection")
        observation = super().observe()
        if self.fail == "nan":
            return Observation(0.0, np.full(7, np.nan), np.zeros(7), observation.ee_position_base, observation.ee_quat_base, 0.08)
        return observation


@pytest.mark.parametrize(("fail", "raised"), [("raise", OSError), ("nan", RobotFault)])
def test_a_failure_inside_the_filter_commands_zero_before_it_propagates(fail: str, raised: type[BaseException]) -> None:
    robot = FailingRobot()
    safety = SafetyFilter(robot)
    safety.command(np.array([0.2, 0, 0, 0, 0, 0]), 1.0)
    robot.fail = fail
    with pytest.raises(raised):
        safety.command(np.array([0.2, 0, 0, 0, 0, 0]), 1.0)
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
    assert robot.received[-1][1] == 1.0 and len(robot.received) == 2
    np.testing.assert_array_equal(safety.last_twist_base, np.zeros(6))


@dataclass
class RefusingRobot(RecordingRobot):
    """A stand-in backend whose `command` raises for any motion (it accepts zero velocity)."""

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        super().command(twist_base, gripper)
        if np.any(twist_base):
            raise RobotFault("reflex: the motion was aborted")


def test_a_backend_that_fails_a_motion_is_then_commanded_zero() -> None:
    robot = RefusingRobot()
    safety = SafetyFilter(robot)
    with pytest.raises(RobotFault):
        safety.command(np.array([0.2, 0, 0, 0, 0, 0]), 0.0)
    assert len(robot.received) == 2
    np.testing.assert_array_equal(robot.received[-1][0], np.zeros(6))
