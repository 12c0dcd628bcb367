"""The scene: composition, seeded layouts, state snapshots, grasp assist rules (real MuJoCo)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lilac_robot.robot import kinematics
from lilac_robot.world import objects
from lilac_robot.world.layout import NOMINAL_RANGES, SHIFT_RANGE_M, sample_layout
from lilac_robot.world.scene import World
from lilac_robot.world.arm import HOME_JOINT_POSITIONS


@pytest.fixture(scope="module")
def world() -> World:
    return World(seed=0)


def test_home_tcp_matches_published_kinematics_to_1mm(world: World) -> None:
    world.reset(0)
    position, quat = world.tcp_pose()
    expected_position, expected_quat = kinematics.tcp_pose(HOME_JOINT_POSITIONS)
    assert np.linalg.norm(position - expected_position) < 1e-3
    assert abs(abs(float(np.dot(quat, expected_quat))) - 1.0) < 1e-6


def test_every_tracked_object_rests_on_its_support_after_settling(world: World) -> None:
    world.reset(5)
    start = {name: world.object_pose(name)[0] for name in objects.TRACKED_OBJECTS}
    world.step(500)
    for name in objects.TRACKED_OBJECTS:
        moved = np.linalg.norm(world.object_pose(name)[0] - start[name])
        assert moved < 0.005, f"{name} moved {moved:.4f} m while settling"
    bowl_z = world.object_pose("bowl")[0][2]
    assert bowl_z == pytest.approx(objects.PEDESTAL_HEIGHT_M, abs=0.003)
    cup = world.object_pose("cup")[0]
    marbles = world.marble_positions()
    assert np.all(np.linalg.norm(marbles[:, :2] - cup[:2], axis=1) < objects.CUP.inner_radius)
    assert np.all(marbles[:, 2] < objects.CUP.height)


def test_seed_determines_the_layout_and_seeds_differ() -> None:
    assert sample_layout(7) == sample_layout(7)
    assert sample_layout(7) != sample_layout(8)


@pytest.mark.parametrize("seed", range(20))
def test_nominal_layouts_stay_in_documented_ranges(seed: int) -> None:
    layout = sample_layout(seed)
    for name, placement in layout.placements.items():
        (x_lo, x_hi), (y_lo, y_hi), (yaw_lo, yaw_hi) = NOMINAL_RANGES[name]
        assert x_lo <= placement.x <= x_hi and y_lo <= placement.y <= y_hi
        assert math.radians(yaw_lo) - 1e-9 <= placement.yaw <= math.radians(yaw_hi) + 1e-9


@pytest.mark.parametrize("seed", range(20))
def test_shifted_layouts_lie_5_to_10_cm_outside_the_nominal_ranges(seed: int) -> None:
    layout = sample_layout(seed, "shifted")
    for name, placement in layout.placements.items():
        (x_lo, x_hi), (y_lo, y_hi), _ = NOMINAL_RANGES[name]
        outside = max(x_lo - placement.x, placement.x - x_hi, y_lo - placement.y, placement.y - y_hi)
        assert SHIFT_RANGE_M[0] - 1e-9 <= outside <= SHIFT_RANGE_M[1] + 1e-9, name


def test_state_snapshot_restores_the_trajectory_exactly(world: World) -> None:
    world.reset(3)
    world.set_gripper(1.0)
    world.step(100)
    snapshot = world.get_state()
    world.step(200)
    after = world.get_state()
    world.set_state(snapshot)
    world.step(200)
    np.testing.assert_array_equal(world.get_state(), after)


def test_grasp_assist_needs_both_fingers_and_a_closed_command(world: World) -> None:
    world.reset(0)
    world.set_gripper(1.0)  # closing on nothing: no weld
    world.step(300)
    assert world.grasp.held_object is None
    assert world.gripper_width() < 0.01


def _finger_object_contacts(world: World, name: str) -> int:
    """Number of active contacts between a finger geom and a geom of object `name`."""
    fingers = {world.model.body("left_finger").id, world.model.body("right_finger").id}
    bodies = world.model.geom_bodyid[world.data.contact.geom[: world.data.ncon]]
    held = world.model.body(name).id
    return int(sum((a in fingers and b == held) or (b in fingers and a == held) for a, b in bodies))


def test_a_welded_grip_switches_finger_contacts_off_and_holds_the_fingers_at_the_grip_width(world: World) -> None:
    from lilac_robot.data.expert import ScriptedExpert
    from lilac_robot.robot.sim import SimRobot

    robot = SimRobot(world, task="pour-coffee")
    observation = robot.reset(4)
    expert = ScriptedExpert("pour-coffee")
    expert.reset(observation)
    conaffinity_open = world.model.geom_conaffinity.copy()
    for _ in range(300):
        command = expert.act(observation)
        robot.command(command.twist_base, command.gripper)
        observation = robot.observe()
        if world.grasp.held_object == "cup":
            break
    assert world.grasp.held_object == "cup", "the expert never gripped the cup"
    grip_width = world.gripper_width()
    assert 0.06 < grip_width < 0.072  # the 0.07 m cup, squeezed by at most ~1 mm per side
    for _ in range(10):  # carry it with the gripper commanded closed
        robot.command(np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0]), 1.0)
        assert _finger_object_contacts(world, "cup") == 0
        assert abs(world.gripper_width() - grip_width) < 1e-3  # not closing through the cup
    robot.command(np.zeros(6), 0.0)
    assert world.grasp.held_object is None
    np.testing.assert_array_equal(world.model.geom_conaffinity, conaffinity_open)


def test_worlds_never_share_a_model_and_a_released_model_comes_back_as_compiled() -> None:
    import gc

    from lilac_robot.world import scene_build as scene

    # Worlds of earlier tests caught in reference cycles must not be freed mid-test (their models
    # would be handed out before the one this test releases): collect them now, then hold the GC.
    gc.collect()
    gc.disable()
    try:
        _check_model_reuse(scene)
    finally:
        gc.enable()


def _check_model_reuse(scene) -> None:
    first, second = World(seed=3), World(seed=3)
    assert first.model is not second.model
    # What a held grasp and a careless caller change on the first World's model ...
    first.model.geom_conaffinity[:] = 0
    first.model.eq_data[:] = 1.0
    first.model.opt.timestep = 0.01
    assert second.model.opt.timestep == scene.PHYSICS_DT_S and np.any(second.model.geom_conaffinity)
    released = id(first.model)  # the pool keeps the object alive, so its id stays unique
    del first
    third = World(seed=3)  # ... is undone when its model is handed out again
    assert id(third.model) == released and third.model is not second.model
    assert third.model.opt.timestep == scene.PHYSICS_DT_S
    np.testing.assert_array_equal(third.model.geom_conaffinity, second.model.geom_conaffinity)
    np.testing.assert_array_equal(third.model.eq_data, second.model.eq_data)
    # Stepped in turns, with the gripper closing on nothing, the two Worlds stay identical.
    for w in (second, third):
        w.reset(3)
        w.set_arm_reference(HOME_JOINT_POSITIONS, np.full(7, 0.05))
        w.set_gripper(1.0)
    for _ in range(20):
        second.step(10)
        third.step(10)
    np.testing.assert_array_equal(second.get_state(), third.get_state())


def test_a_model_someone_still_holds_is_not_handed_out_again() -> None:
    world = World(seed=1)
    kept = world.model
    del world
    assert World(seed=1).model is not kept
