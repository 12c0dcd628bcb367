"""The safety filter's workspace box bounds the hand's geometry, checked against MuJoCo.

* The flange geometry's points bound every collision vertex of link 7, the hand and the fingers of
  the scene's own MuJoCo model, at any arm configuration and finger opening, with no slack.
* On the simulated arm (MuJoCo physics, mink IK, the real filter, the table cleared of objects so
  nothing but the filter stops the hand): driven down at full speed with the hand tilted up to
  1 rad, or tilting further into the table, no robot geom ever touches the table, and the hand
  does come down to the margin (the filter, not something else, stopped it).
* The servos' lag: driven at full speed into each face, the arm's geometry overshoots the stop the
  filter commanded by less than the margin (3 mm). Measured on these runs and 40 random tilts and
  twists (commit 13092ea): the worst overshoot past the shrunk box is 1.12 mm at 10 Hz (down at
  0.25 m/s while rolling at 1 rad/s), none at 100 Hz (the filter brakes over the last 0.1 s; the
  TCP-only filter before it let the arm 1.35 mm out there). The measured TCP speed under a
  0.25 m/s command peaks at 0.279 m/s at 10 Hz and 0.273 m/s at 100 Hz, for a period after a step
  in the command: the speed limit bounds what is commanded, the servos overshoot it briefly.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from lilac_robot.robot.flange_geometry import FLANGE_BODIES, flange_geometry_points_tcp
from lilac_robot.robot.kinematics import JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD, tcp_transform
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.robot.sim import SimRobot
from lilac_robot.world import rotations
from lilac_robot.world.scene import World

LIMITS = SafetyLimits()
INNER_LOWER = LIMITS.workspace_lower_base + LIMITS.geometry_margin_m
INNER_UPPER = LIMITS.workspace_upper_base - LIMITS.geometry_margin_m
HAND_DOWN = np.array([0.0, 1.0, 0.0, 0.0])
"""The TCP orientation with the hand pointing straight down (the home pose's), (w, x, y, z)."""
SPEED_OVERSHOOT_BOUND = 1.2
"""The arm's measured TCP speed stays within 20 % of the commanded limit."""


@pytest.fixture(scope="module")
def world() -> World:
    return World(0)


def flange_vertices_world(world: World) -> np.ndarray:
    """(N, 3) every collision vertex of the flange bodies in the scene model, as MuJoCo places them, m."""
    model, data = world.model, world.data
    bodies = {model.body(name).id for name in FLANGE_BODIES}
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    vertices = []
    for geom in range(model.ngeom):
        if model.geom_bodyid[geom] in bodies and (model.geom_contype[geom] or model.geom_conaffinity[geom]):
            if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = model.geom_dataid[geom]
                local = model.mesh_vert[model.mesh_vertadr[mesh] : model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
            else:
                assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX
                local = corners * model.geom_size[geom]
            vertices.append(data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T)
    return np.vstack(vertices)


def test_flange_points_bound_every_collision_vertex_at_any_configuration(world: World) -> None:
    rng = np.random.default_rng(11)
    model, data = world.model, world.data
    arm = [model.joint(f"fr3_joint{i}").qposadr[0] for i in range(1, 8)]
    fingers = [model.joint(name).qposadr[0] for name in ("finger_joint1", "finger_joint2")]
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    tightest = np.inf
    for _ in range(40):
        q = rng.uniform(JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD)
        data.qpos[arm] = q
        data.qpos[fingers] = rng.uniform(0.0, 0.04, 2)
        mujoco.mj_kinematics(model, data)
        vertices = flange_vertices_world(world)
        tcp = tcp_transform(q)
        points = tcp[:3, 3] + flange_geometry_points_tcp() @ tcp[:3, :3].T
        # Along every axis and every direction the points reach at least as far as any vertex.
        assert np.all(points.min(axis=0) <= vertices.min(axis=0) + 1e-7)
        assert np.all(points.max(axis=0) >= vertices.max(axis=0) - 1e-7)
        assert np.all((points @ directions.T).max(axis=0) >= (vertices @ directions.T).max(axis=0) - 1e-7)
        tightest = min(tightest, float(np.min(points.max(axis=0) - vertices.max(axis=0))))
    assert tightest < 0.01  # not a loose bound: some configuration's vertices come within 1 cm of it
    world.reset(0)


def test_flange_points_are_the_hull_of_the_fingers_at_both_ends_of_their_stroke(world: World) -> None:
    """Each hull point is a vertex of the geometry with the fingers closed or fully open (no slack)."""
    model, data = world.model, world.data
    arm = [model.joint(f"fr3_joint{i}").qposadr[0] for i in range(1, 8)]
    fingers = [model.joint(name).qposadr[0] for name in ("finger_joint1", "finger_joint2")]
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.8, 0.1])
    tcp = tcp_transform(q)
    points = tcp[:3, 3] + flange_geometry_points_tcp() @ tcp[:3, :3].T
    both_ends = []
    for opening in (0.0, 0.04):
        data.qpos[arm] = q
        data.qpos[fingers] = opening
        mujoco.mj_kinematics(model, data)
        both_ends.append(flange_vertices_world(world))
    vertices = np.vstack(both_ends)
    nearest = np.min(np.linalg.norm(points[:, None, :] - vertices[None, :, :], axis=2), axis=1)
    assert np.max(nearest) < 1e-6
    world.reset(0)


def clear_the_table(robot: SimRobot) -> None:
    """Drop every object 0.5 m, under the table top, so only the table is near the hand."""
    model, data = robot.world.model, robot.world.data
    for joint in range(model.njnt):
        name = model.joint(joint).name
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE:
            data.qpos[model.jnt_qposadr[joint] + 2] -= 0.5
        elif name.startswith("marble") and name.endswith("z"):
            data.qpos[model.jnt_qposadr[joint]] -= 0.5
    mujoco.mj_forward(model, data)


def robot_table_clearance(robot: SimRobot) -> float:
    """Smallest signed distance between any robot geom (the base excepted) and the table, m."""
    model, data = robot.world.model, robot.world.data
    table = model.geom("table").id
    base = model.body("fr3_link0").id
    clearance = np.inf
    for geom in range(model.ngeom):
        body = model.geom_bodyid[geom]
        if robot.world._is_robot_body[body] and body != base and (model.geom_contype[geom] or model.geom_conaffinity[geom]):
            clearance = min(clearance, mujoco.mj_geomDistance(model, data, geom, table, 0.05, None))
    return float(clearance)


def geometry_beyond_inner_box(robot: SimRobot) -> float:
    """How far the arm's flange geometry is outside the box shrunk by the margin, m (< 0: inside)."""
    tcp = tcp_transform(robot.world.arm_joint_positions())
    points = tcp[:3, 3] + flange_geometry_points_tcp() @ tcp[:3, :3].T
    return float(max(np.max(INNER_LOWER - points.min(axis=0)), np.max(points.max(axis=0) - INNER_UPPER)))


def move_to(safety: SafetyFilter, rate_hz: float, position: np.ndarray, quat: np.ndarray, seconds: float = 6.0) -> None:
    """Servo the TCP to (position, quat) through the filter with a proportional twist."""
    for _ in range(int(seconds * rate_hz)):
        observation = safety.observe()
        turn = rotations.rotvec(rotations.multiply(quat, rotations.inverse(observation.ee_quat_base)))
        linear = np.clip(2.0 * (position - observation.ee_position_base), -0.2, 0.2)
        safety.command(np.concatenate([linear, np.clip(turn, -0.5, 0.5)]), 0.0)


def tilted_hand(rate_hz: float, axis_angle_rad: float, tilt_rad: float, height_m: float = 0.3) -> tuple[SimRobot, SafetyFilter, float]:
    """A simulated arm behind the filter, table cleared, hand tilted `tilt_rad` about the horizontal
    axis at `axis_angle_rad` from base x, TCP at (0.45, 0, height); also the tilt reached, rad."""
    robot = SimRobot(control_rate_hz=rate_hz)
    safety = SafetyFilter(robot)
    start = safety.reset(0)
    clear_the_table(robot)
    axis = np.array([np.cos(axis_angle_rad), np.sin(axis_angle_rad), 0.0])
    target = rotations.multiply(rotations.from_axis_angle(axis, tilt_rad), start.ee_quat_base)
    move_to(safety, rate_hz, np.array([0.45, 0.0, height_m]), target)
    reached = float(
        np.linalg.norm(rotations.rotvec(rotations.multiply(safety.observe().ee_quat_base, rotations.inverse(start.ee_quat_base))))
    )
    return robot, safety, reached


def drive(
    robot: SimRobot, safety: SafetyFilter, twist: np.ndarray, seconds: float, max_tilt_rad: float = np.inf
) -> tuple[float, float, float]:
    """Hold `twist` through the filter (its rotation only while the hand is tilted less than
    `max_tilt_rad` from pointing down); (smallest robot-table clearance, worst overshoot past the
    shrunk box, peak TCP speed) over every control period, m, m, m/s."""
    rate_hz = robot.control_rate_hz
    clearance, beyond, peak_speed = np.inf, -np.inf, 0.0
    previous = safety.observe().ee_position_base
    for _ in range(int(seconds * rate_hz)):
        tilt = float(np.linalg.norm(rotations.rotvec(rotations.multiply(safety.observe().ee_quat_base, rotations.inverse(HAND_DOWN)))))
        safety.command(twist if tilt < max_tilt_rad else np.concatenate([twist[:3], np.zeros(3)]), 0.0)
        position = robot.world.tcp_pose()[0]
        peak_speed = max(peak_speed, float(np.linalg.norm(position - previous)) * rate_hz)
        previous = position
        clearance = min(clearance, robot_table_clearance(robot))
        beyond = max(beyond, geometry_beyond_inner_box(robot))
    return clearance, beyond, peak_speed


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rate_hz=st.sampled_from([10.0, 100.0]),
    axis_angle_rad=st.floats(-np.pi, np.pi),
    tilt_rad=st.floats(0.0, 1.0),
    roll_into_table=st.booleans(),
)
@example(rate_hz=10.0, axis_angle_rad=0.0, tilt_rad=1.0, roll_into_table=False)
@example(rate_hz=100.0, axis_angle_rad=np.pi, tilt_rad=1.0, roll_into_table=False)
@example(rate_hz=10.0, axis_angle_rad=np.pi / 2, tilt_rad=1.0, roll_into_table=True)
@example(rate_hz=100.0, axis_angle_rad=-np.pi / 2, tilt_rad=0.6, roll_into_table=True)
@example(rate_hz=10.0, axis_angle_rad=0.0, tilt_rad=0.3, roll_into_table=True)
@example(rate_hz=10.0, axis_angle_rad=-1.75, tilt_rad=0.0, roll_into_table=True)
def test_no_hand_or_finger_geom_touches_the_table_under_a_downward_command(
    rate_hz: float, axis_angle_rad: float, tilt_rad: float, roll_into_table: bool
) -> None:
    robot, safety, reached = tilted_hand(rate_hz, axis_angle_rad, tilt_rad)
    assert abs(reached - tilt_rad) < 0.1, f"the hand reached a tilt of {reached:.2f} rad, not {tilt_rad:.2f}"
    down = np.array([0.0, 0.0, -0.25, 0.0, 0.0, 0.0])
    if roll_into_table:  # and tilt further at the full rate, up to 1 rad: the hand's edge swings down too
        down[3:5] = [np.cos(axis_angle_rad), np.sin(axis_angle_rad)]
    clearance, beyond, _ = drive(robot, safety, down, seconds=2.0, max_tilt_rad=1.0)
    # Then straight down: while a turn is commanded the filter keeps room for the wrist's swing
    # even when the arm cannot turn further, so only a pure descent shows where it stops the hand.
    settled_clearance, settled_beyond, _ = drive(robot, safety, np.concatenate([down[:3], np.zeros(3)]), seconds=1.0)
    clearance, beyond = min(clearance, settled_clearance), max(beyond, settled_beyond)
    assert clearance > 0.0, f"a robot geom came {-clearance * 1000:.2f} mm into the table"
    assert beyond < LIMITS.geometry_margin_m
    lowest = robot_table_clearance(robot)
    assert lowest < LIMITS.geometry_margin_m + 0.0015, "the hand stopped well above the margin: something else held it"


@pytest.mark.parametrize("rate_hz", [10.0, 100.0])
@pytest.mark.parametrize(
    ("start", "twist"),
    [
        ((0.45, 0.0, 0.2), (0.0, 0.0, -0.25, 1.0, 0.0, 0.0)),  # down while rolling at the full rate
        ((0.65, 0.0, 0.3), (0.25, 0.0, 0.0, 0.0, 0.0, 0.0)),  # forward
        ((0.40, 0.35, 0.3), (0.0, 0.25, 0.0, 0.0, 0.0, 0.0)),  # left
        ((0.40, -0.35, 0.3), (0.0, -0.25, 0.0, 0.0, 0.0, 0.0)),  # right
        ((0.40, 0.0, 0.6), (0.0, 0.0, 0.25, 0.0, 0.0, 0.0)),  # up
        ((0.30, 0.0, 0.3), (-0.25, 0.0, 0.0, 0.0, 0.0, 0.0)),  # back towards the base
    ],
)
def test_servo_overshoot_past_a_commanded_stop_stays_inside_the_margin(rate_hz: float, start: tuple, twist: tuple) -> None:
    robot = SimRobot(control_rate_hz=rate_hz)
    safety = SafetyFilter(robot)
    home = safety.reset(0)
    clear_the_table(robot)
    move_to(safety, rate_hz, np.array(start), home.ee_quat_base, seconds=4.0)
    clearance, beyond, peak_speed = drive(robot, safety, np.array(twist), seconds=2.0)  # braking from 0.25 m/s takes 0.5 s
    assert beyond < LIMITS.geometry_margin_m, f"the arm overshot the commanded stop by {beyond * 1000:.2f} mm"
    assert clearance > 0.0
    assert peak_speed < SPEED_OVERSHOOT_BOUND * LIMITS.max_linear_speed
    assert geometry_beyond_inner_box(robot) > -LIMITS.geometry_margin_m, "the hand stopped short of the face"


def test_rolling_into_the_table_at_10_hz_about_the_overshoot_axis_keeps_the_fingers_off_it() -> None:
    """Found by hypothesis: with the exponential closing alone the approach braked from 0.2 to
    0.08 m/s in one period, the servos overshot the reference by 12 mm and a finger pad touched the
    table (-1.5 mm); the braking bound (`workspace_guard.braking_room`) keeps it off."""
    axis_angle_rad = -1.28125
    robot, safety, _ = tilted_hand(10.0, axis_angle_rad, 0.0)
    down = np.array([0.0, 0.0, -0.25, np.cos(axis_angle_rad), np.sin(axis_angle_rad), 0.0])
    clearance, _, _ = drive(robot, safety, down, seconds=2.0, max_tilt_rad=1.0)
    assert clearance > 0.0, f"a robot geom came {-clearance * 1000:.2f} mm into the table"
