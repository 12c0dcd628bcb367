"""The joint-velocity command path (LILA's action space): SafetyFilter.command_joint_velocity never
lets a command past the joint speed, the joint range, the Cartesian speed or the workspace box;
SimRobot follows it; the twist view J(q) B^T is the motion's TCP twist.

As in `test_safety.py`, the property tests wrap a recording stand-in backend (they are about the
filter's output, which a recorder observes exactly); `test_sim_robot_moves_at_the_filtered_joint_velocities`
drives the real MuJoCo `SimRobot`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_safety import RecordingRobot, admissible, any_configuration, any_gripper

from lilac_robot.robot.base import JointVelocityRobot
from lilac_robot.robot.kinematics import (
    JOINT_LOWER_LIMITS_RAD,
    JOINT_SPEED_LIMITS_RAD_S,
    JOINT_UPPER_LIMITS_RAD,
    tcp_jacobian,
    tcp_transform,
    twist_view,
)
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.robot.sim import SimRobot
from lilac_robot.robot.workspace_guard import closing_fraction
from lilac_robot.world.arm import HOME_JOINT_POSITIONS

LIMITS = SafetyLimits()


@dataclass
class JointRecordingRobot(RecordingRobot):
    """`RecordingRobot` that also records joint-velocity commands."""

    received_joint: list[tuple[np.ndarray, float]] = field(default_factory=list)

    def command_joint_velocity(self, joint_velocities: np.ndarray, gripper: float) -> None:
        self.received_joint.append((joint_velocities, gripper))


def assert_joint_command_within_limits(robot: JointRecordingRobot, limits: SafetyLimits) -> None:
    """What reached the backend keeps every joint, Cartesian and workspace limit from every configuration."""
    q_dot, gripper = robot.received_joint[-1]
    assert isinstance(q_dot, np.ndarray) and q_dot.shape == (7,) and q_dot.dtype == np.float64 and np.all(np.isfinite(q_dot))
    assert type(gripper) is float and 0.0 <= gripper <= 1.0
    assert np.all(np.abs(q_dot) <= limits.max_joint_speed_fraction * JOINT_SPEED_LIMITS_RAD_S * (1 + 1e-12))
    period_s = 1.0 / robot.control_rate_hz
    closing = closing_fraction(period_s)
    lower = JOINT_LOWER_LIMITS_RAD + limits.joint_limit_margin_rad
    upper = JOINT_UPPER_LIMITS_RAD - limits.joint_limit_margin_rad
    for q in [robot.joint_positions] + ([] if robot.reference_joint_positions is None else [robot.reference_joint_positions]):
        after = q + q_dot * period_s
        assert np.all(after <= q + closing * np.maximum(0.0, upper - q) + 1e-12), "a joint closes on its upper limit too fast or passes it"
        assert np.all(after >= q + closing * np.minimum(0.0, lower - q) - 1e-12), "a joint closes on its lower limit too fast or passes it"
        twist = tcp_jacobian(q) @ q_dot
        assert np.linalg.norm(twist[:3]) <= limits.max_linear_speed * (1 + 1e-9)
        assert np.linalg.norm(twist[3:]) <= limits.max_angular_speed * (1 + 1e-9)
        single = JointRecordingRobot(control_rate_hz=robot.control_rate_hz, joint_positions=q)
        assert admissible(single, twist, limits), "the hand would leave the box, leave it further, or close on a face too fast"


any_joint_velocities = st.one_of(
    hnp.arrays(dtype=np.float64, shape=7, elements=st.floats(-20.0, 20.0)),
    hnp.arrays(dtype=np.float64, shape=7, elements=st.floats(-1e300, 1e300)),
    hnp.arrays(dtype=np.float64, shape=7, elements=st.floats(allow_nan=True, allow_infinity=True)),
    hnp.arrays(dtype=np.float64, shape=hnp.array_shapes(max_dims=2, max_side=8)),
    st.lists(st.floats(-3.0, 3.0), max_size=9),
    st.none(),
    st.text(max_size=7),
)
near_the_box = SafetyLimits(workspace_min_base=(0.25, -0.3, 0.25), workspace_max_base=(0.6, 0.3, 0.8))


@settings(max_examples=300, deadline=None)
@given(
    q_dot=any_joint_velocities,
    gripper=any_gripper,
    configuration=any_configuration,
    reference=st.one_of(st.none(), any_configuration),
    limits=st.sampled_from([LIMITS, near_the_box, SafetyLimits(max_joint_speed_fraction=0.3, joint_limit_margin_rad=0.08)]),
    rate=st.sampled_from([10.0, 20.0, 50.0]),
)
def test_nothing_past_a_joint_or_cartesian_limit_reaches_the_backend(
    q_dot: object, gripper: object, configuration: np.ndarray, reference: np.ndarray | None, limits: SafetyLimits, rate: float
) -> None:
    robot = JointRecordingRobot(control_rate_hz=rate, joint_positions=configuration, reference_joint_positions=reference)
    SafetyFilter(robot, limits).command_joint_velocity(q_dot, gripper)
    assert len(robot.received_joint) == 1 and not robot.received
    assert_joint_command_within_limits(robot, limits)


def test_a_safe_joint_velocity_passes_unchanged_and_a_fast_one_keeps_its_direction() -> None:
    robot = JointRecordingRobot()
    safety = SafetyFilter(robot)
    slow = np.array([0.05, -0.05, 0.02, 0.03, 0.0, -0.04, 0.1])
    safety.command_joint_velocity(slow, 1.0)
    assert np.array_equal(robot.received_joint[-1][0], slow) and robot.received_joint[-1][1] == 1.0
    assert safety.counters.speed_clipped == 0 and safety.counters.joint_limit_clipped == 0
    np.testing.assert_allclose(safety.last_twist_base, tcp_jacobian(HOME_JOINT_POSITIONS) @ slow)
    fast = slow * 40
    safety.command_joint_velocity(fast, 1.0)
    sent = robot.received_joint[-1][0]
    assert 0 < np.linalg.norm(sent) < np.linalg.norm(fast) and safety.counters.speed_clipped == 1
    np.testing.assert_allclose(sent / np.linalg.norm(sent), fast / np.linalg.norm(fast))


def test_a_joint_at_its_limit_may_come_back_but_not_go_further() -> None:
    at_limit = HOME_JOINT_POSITIONS.copy()
    at_limit[6] = JOINT_UPPER_LIMITS_RAD[6]  # the hand turned as far as it goes
    robot = JointRecordingRobot(joint_positions=at_limit)
    safety = SafetyFilter(robot)
    outwards = np.zeros(7)
    outwards[6] = 0.2
    safety.command_joint_velocity(outwards, 0.0)
    assert np.array_equal(robot.received_joint[-1][0], np.zeros(7)) and safety.counters.joint_limit_clipped == 1
    safety.command_joint_velocity(-outwards, 0.0)
    assert np.array_equal(robot.received_joint[-1][0], -outwards)


def test_a_motion_that_would_push_the_hand_through_the_table_is_stopped_short() -> None:
    home_tcp_z = float(tcp_transform(HOME_JOINT_POSITIONS)[2, 3])
    limits = SafetyLimits(workspace_min_base=(0.1, -0.66, home_tcp_z - 0.03))  # the box's floor 3 cm under the TCP
    robot = JointRecordingRobot()
    safety = SafetyFilter(limits=limits, robot=robot)
    down = np.linalg.pinv(tcp_jacobian(HOME_JOINT_POSITIONS)) @ np.array([0.0, 0.0, -0.2, 0.0, 0.0, 0.0])
    safety.command_joint_velocity(down, 0.0)
    sent = robot.received_joint[-1][0]
    assert safety.counters.workspace_clipped == 1 and 0 <= np.linalg.norm(sent) < np.linalg.norm(down)
    assert_joint_command_within_limits(robot, limits)


@pytest.mark.parametrize("q_dot", [np.full(6, 0.1), np.array([np.nan] * 7), "fast", None])
def test_malformed_joint_velocities_become_zero_with_the_gripper_held(q_dot: object) -> None:
    robot = JointRecordingRobot()
    safety = SafetyFilter(robot)
    safety.command_joint_velocity(np.zeros(7), 1.0)
    safety.command_joint_velocity(q_dot, 0.0)
    assert np.array_equal(robot.received_joint[-1][0], np.zeros(7)) and robot.received_joint[-1][1] == 1.0
    assert safety.counters.rejected == 1


def test_a_backend_without_joint_velocities_is_refused() -> None:
    with pytest.raises(TypeError, match="no joint-velocity commands"):
        SafetyFilter(RecordingRobot()).command_joint_velocity(np.zeros(7), 0.0)


def test_sim_robot_moves_at_the_filtered_joint_velocities() -> None:
    robot = SimRobot()
    assert isinstance(robot, JointVelocityRobot)
    safety = SafetyFilter(robot)
    q_dot = np.array([0.2, 0.1, -0.1, 0.15, 0.0, -0.1, 0.3])
    start = robot.observe().joint_positions
    for _ in range(10):
        safety.command_joint_velocity(q_dot, 0.0)
    moved = robot.observe().joint_positions - start
    np.testing.assert_allclose(moved, q_dot * 1.0, atol=0.01)  # 1 s of motion, tracked within 10 mrad
    assert safety.counters.speed_clipped == 0 and safety.counters.workspace_clipped == 0


def test_twist_view_is_the_twist_each_axis_makes() -> None:
    basis = np.array([[1.0, 0, 0, 0, 0, 0, 0], [0, 0.5, 0, 0.5, 0, 0, 0]])
    view = twist_view(HOME_JOINT_POSITIONS, basis)
    assert view.shape == (6, 2)
    step = 1e-6
    for axis in range(2):
        before, after = tcp_transform(HOME_JOINT_POSITIONS), tcp_transform(HOME_JOINT_POSITIONS + step * basis[axis])
        np.testing.assert_allclose((after[:3, 3] - before[:3, 3]) / step, view[:3, axis], atol=1e-5)
    assert view[1, 0] > 0.25  # joint 1 turns the hand, 0.31 m in front of the base, to the robot's left
    with pytest.raises(ValueError, match="shape"):
        twist_view(HOME_JOINT_POSITIONS, np.ones(7))
