"""The scripted expert on the real simulation: solves each task, and recovers when driven badly.

The full 50-seed acceptance table is `lilac world expert --task all --seeds 50`; these tests run
a small sample so the suite stays fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from lilac_robot.data.expert import ScriptedExpert
from lilac_robot.data.expert_geometry import pour_frame, pour_place_tolerance
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.expert_session import rollout
from lilac_robot.world import objects
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS, marbles_inside, marbles_poured, tilt_rad


@pytest.fixture(scope="module")
def world() -> World:
    return World(0)


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_expert_solves_each_task_on_two_seeds(world: World, task_id: str) -> None:
    robot = SimRobot(world, task=task_id)
    for seed in (11, 12):
        result = rollout(robot, task_id, seed)
        assert result.success, f"{task_id} seed {seed}: {result.failure_cause}"


def test_expert_places_the_bowl_where_the_arm_may_reach_on_a_tray_at_the_workspace_edge() -> None:
    """Shifted scene 1 puts the tray 0.53 m to the right: at its centre the TCP, holding the bowl by
    its rim, would have to leave the safety filter's workspace box (y >= -0.55 m)."""
    world = World(1, "shifted")
    assert world.object_pose("tray")[0][1] < -0.48
    result = rollout(SimRobot(world, task="pick-cereal"), "pick-cereal", 1)
    assert result.success, result.failure_cause


@pytest.mark.parametrize("task_id", ["pick-banana", "pour-cereal"])
def test_expert_still_succeeds_when_its_commands_are_executed_badly(world: World, task_id: str) -> None:
    """A driver that follows the expert's twist at half speed, with noise and lost steps."""
    rng = np.random.default_rng(0)
    robot = SimRobot(world, task=task_id)
    observation = robot.reset(4)
    expert = ScriptedExpert(task_id)
    expert.reset(observation)
    status = robot.task_status
    for _ in range(int(robot.task.time_limit_s * robot.control_rate_hz) + 1):
        command = expert.act(observation)
        twist = 0.5 * command.twist_base + rng.normal(0.0, 0.01, 6)
        if rng.random() < 0.2:
            twist = np.zeros(6)
        robot.command(twist, command.gripper)
        observation = robot.observe()
        status = robot.task_status
        if status.done:
            break
    assert status.success, status.failure_cause


def test_expert_regrasps_after_the_object_is_knocked_out_of_the_hand(world: World) -> None:
    robot = SimRobot(world, task="pick-banana")
    observation = robot.reset(6)
    expert = ScriptedExpert("pick-banana")
    expert.reset(observation)
    phases = []
    released = False
    for _ in range(300):
        command = expert.act(observation)
        phases.append(expert.phase)
        gripper = command.gripper
        if expert.phase == "transport" and not released:
            released = True
            gripper = 0.0  # the driver opens the hand mid-transport: the banana falls
            for _ in range(15):
                robot.command(np.zeros(6), gripper)
            observation = robot.observe()
            continue
        robot.command(command.twist_base, gripper)
        observation = robot.observe()
        if robot.task.status.success:
            break
    after = phases[phases.index("transport") + 1 :]
    assert "approach" in after or "descend" in after  # went back for the banana
    assert expert.phase in ("retreat", "done", "release")


def test_pour_tilts_the_cup_and_lifting_never_alternates_with_transport(world: World) -> None:
    """The marbles end in the mug, out of the cup, after a tilt past 90 degrees (not a cup held over it)."""
    robot = SimRobot(world, task="pour-coffee")
    observation = robot.reset(3)
    expert = ScriptedExpert("pour-coffee")
    expert.reset(observation)
    phases, max_tilt_rad = [], 0.0
    while not robot.task.status.done:
        command = expert.act(observation)
        phases.append(expert.phase)
        robot.command(command.twist_base, command.gripper)
        observation = robot.observe()
        max_tilt_rad = max(max_tilt_rad, tilt_rad(world, "cup"))
    assert robot.task.status.success, robot.task.status.failure_cause
    assert max_tilt_rad > np.radians(90.0)
    poured = marbles_poured(world, "mug", objects.MUG)
    assert poured.mean() >= 0.6 and not (poured & marbles_inside(world, "cup", objects.CUP)).any()
    starts = [phase for i, phase in enumerate(phases) if i == 0 or phase != phases[i - 1]]
    assert starts.count("lift") == 1 and starts.count("transport") == 1, starts
    assert starts.index("tilt") > starts.index("lower") > starts.index("transport")


@pytest.mark.parametrize(("task_id", "tilts"), [("pour-cereal", True), ("pour-coffee", False)])
def test_the_pour_starts_within_the_targets_room_when_the_cup_stops_short(world: World, task_id: str, tilts: bool) -> None:
    """A person's cup stopping 1.5 cm sideways off its pour place: over the bowl (2 cm of tolerance,
    `pour_place_tolerance`) the expert tilts and the marbles land in the bowl; over the mug (1 cm) it keeps
    bringing the cup closer (the commands that would are not executed here), so it never tilts."""
    robot = SimRobot(world, task=task_id)
    observation = robot.reset(3)
    expert = ScriptedExpert(task_id)
    expert.reset(observation)
    target_name = TASK_SPECS[task_id].target
    for _ in range(int(25 * expert.control_rate_hz)):
        command = expert.act(observation)
        twist = np.array(command.twist_base, dtype=float)
        frame = pour_frame(task_id, observation)
        place = frame.edge_target - objects.CUP.outer_radius * frame.direction
        offset = np.asarray(observation.object_positions_base["cup"])[:2] - place[:2]
        if expert.phase == "lower" and np.linalg.norm(offset) <= 0.015:
            twist[:2] -= min(0.0, float(twist[:2] @ offset)) * offset / float(offset @ offset)  # no closer sideways
        robot.command(twist, command.gripper)
        observation = robot.observe()
        if robot.task.status.done or expert.phase == "tilt":
            break
    assert (expert.phase == "tilt") == tilts, expert.phase
    assert pour_place_tolerance(task_id) == pytest.approx(0.02 if task_id == "pour-cereal" else 0.01)
    if tilts:
        while not robot.task.status.done:
            command = expert.act(observation)
            robot.command(command.twist_base, command.gripper)
            observation = robot.observe()
        assert robot.task.status.success, robot.task.status.failure_cause
        assert marbles_poured(world, target_name, objects.BOWL).mean() >= 0.6


def test_unknown_task_is_rejected() -> None:
    with pytest.raises(ValueError):
        ScriptedExpert("juggle")
