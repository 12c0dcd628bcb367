# Exercised by tests/test_lila_twin.py
"""Replay recorded episodes in simulation: `lilac data replay DATASET`.

Each task episode is laid out in its own recorded scene: a generated one by its seed (under the
dataset's condition), an imported LILA one by its twin (`data/lila_twin.demonstration_layout`).
The arm starts at rest at the recorded first joint positions q_0 and then follows the recorded
joint path through a joint-position servo: each control period, the joint velocity
(q_{k+1} - r) / T that takes the servo reference r to the next recorded state in one period T goes
through `SafetyFilter.command_joint_velocity` to `SimRobot` (whose reference moves on at it), with
the gripper command recorded for state k (for LILA, toggled at its "<GRIP>" markers). Once the
reference is within `ARRIVED_RAD` of q_{k+1}, k advances. Where the filter shortens a command (a
person moved faster than the safety limits allow, a joint presses on a limit), the replay stays
on the path and takes longer (`slowdown`), and the gripper still toggles where the recording
did, not merely when; recorded joints outside the FR3's range (LILA's Panda reaches further on
joint 4) are aimed at the nearest joint angle inside it. After the last state the arm holds still
for `SETTLE_S`, so what was let go can come to rest. The episode succeeds if the task's own
physical check (`world/tasks.py`) passes before a failure is found.

Replays are deterministic: physics, the filter and the layout depend on the episode alone.
Every result also records what the replay saw, to tell causes apart when one fails:
whether the gripper was ever commanded closed, whether the grasp assist ever held the carried
object, the TCP's distance to the carried object when the gripper first closed, how far the
recording leaves the FR3's joint range, the slowdown, the arm's first contact with the scene,
and how often the filter shortened a command.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from lilac_robot.data.dataset import episode_files, read_manifest
from lilac_robot.data.episode import Episode
from lilac_robot.data.episode_file import read_episode_file
from lilac_robot.data.lila_twin import demonstration_layout
from lilac_robot.errors import UserInputError
from lilac_robot.processes import ordered_map
from lilac_robot.robot.kinematics import JOINT_LOWER_LIMITS_RAD, JOINT_UPPER_LIMITS_RAD
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.world.arm import gripper_closed
from lilac_robot.world.layout import Layout, sample_layout
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS

SETTLE_S: Final[float] = 3.0
ARRIVED_RAD: Final[float] = 0.01  # the servo reference within this of a recorded state on every joint: on to the next
MAX_SLOWDOWN: Final[int] = 10  # a replay may take this many times the recorded steps before it is cut off


@dataclass(frozen=True)
class ReplayResult:
    """One replayed episode: the outcome and what tells its causes apart (module docstring)."""

    file: str
    task: str
    success: bool
    failure_cause: str | None
    gripper_closed: bool  # the recording ever commands the gripper closed
    grasped: bool  # the grasp assist held the carried object at some step
    grasp_distance_m: float | None  # TCP to the carried object's origin when the gripper first closed
    joint_range_excess_rad: float  # how far the recording leaves the FR3's joint range (shrunk by the filter's margin)
    slowdown: float  # control periods the replay took over recorded steps (the filter's speed limits)
    first_contact: str | None  # "robot body/other body" of the arm's first contact with the scene
    joint_limit_clipped: int
    workspace_clipped: int
    speed_clipped: int
    gripper_markers: str | None  # a LILA import's marker quality (none, suspect, consistent); None otherwise


def episode_layout(episode: Episode, condition: str) -> Layout:
    """The recorded scene of `episode`: the LILA twin of an import, else the layout of its seed."""
    if episode.source == "lila-import":
        return demonstration_layout(episode)
    if episode.seed is None:
        raise UserInputError(
            f"an episode of {episode.intent} has no seed and is no LILA import, so its scene is unknown; it cannot be replayed"
        )
    return sample_layout(int(episode.seed), condition, episode.intent)


def _carried_distance(world: World, task: str) -> float:
    """Distance from the TCP to the carried object's body origin, m (its bottom centre; a hand that
    grasps it stands about 2 cm from it for the banana, 8 cm for the cup, 7 cm across and 5 cm
    above for the bowl, 17 cm for the basket's handle)."""
    tcp, _ = world.tcp_pose()
    position, _ = world.object_pose(TASK_SPECS[task].carried)
    return float(np.linalg.norm(tcp - position))


def replay_episode(episode: Episode, condition: str = "nominal", file: str = "") -> ReplayResult:
    """Replay one task episode (module docstring)."""
    world = World()
    world.reset_to_layout(episode_layout(episode, condition))
    world.place_arm(episode.joint_positions[0])
    robot = SimRobot(world, control_rate_hz=episode.control_rate_hz, task=episode.intent)
    guarded = SafetyFilter(robot)
    limits = guarded.limits
    carried = TASK_SPECS[episode.intent].carried
    lower, upper = JOINT_LOWER_LIMITS_RAD + limits.joint_limit_margin_rad, JOINT_UPPER_LIMITS_RAD - limits.joint_limit_margin_rad
    targets = np.clip(episode.joint_positions, lower, upper)
    excess = float(np.max(np.abs(episode.joint_positions - targets)))
    commands = episode.gripper_command
    steps = targets.shape[0] - 1
    grasped, grasp_distance, contact = False, None, None
    index, periods = 0, 0
    settle = round(SETTLE_S * episode.control_rate_hz)
    while periods < MAX_SLOWDOWN * steps + settle:
        status = robot.task_status
        if status is not None and status.done:
            break
        if index == steps:
            settle -= 1
            if settle < 0:
                break
        target = targets[min(index + 1, steps)]
        reference = robot.observe().reference_joint_positions
        gripper = float(commands[index])
        if grasp_distance is None and gripper_closed(gripper):
            grasp_distance = _carried_distance(world, episode.intent)
        guarded.command_joint_velocity((target - reference) * episode.control_rate_hz, gripper)
        periods += 1
        grasped |= world.grasp.held_object == carried
        if index < steps and np.max(np.abs(robot.observe().reference_joint_positions - target)) <= ARRIVED_RAD:
            index += 1
        if contact is None and world.arm_contacts():
            contact = "/".join(world.arm_contacts()[0])
    status = robot.task_status
    assert status is not None
    counters = guarded.counters
    markers = episode.metadata.get("gripper_markers")
    return ReplayResult(
        file=file,
        task=episode.intent,
        success=status.success,
        failure_cause=None if status.success else (status.failure_cause or "not-done"),
        gripper_closed=bool(np.any(gripper_closed(commands))),
        grasped=grasped,
        grasp_distance_m=grasp_distance,
        joint_range_excess_rad=excess,
        slowdown=periods / max(steps, 1),
        first_contact=contact,
        joint_limit_clipped=counters.joint_limit_clipped,
        workspace_clipped=counters.workspace_clipped,
        speed_clipped=counters.speed_clipped,
        gripper_markers=None if markers is None else str(markers),
    )


def _replay_file(job: tuple[str, str]) -> ReplayResult | None:
    path, condition = job
    episode = read_episode_file(Path(path))
    if episode.metadata.get("kind", "task") != "task":
        return None  # a correction has no task to succeed at
    return replay_episode(episode, condition, Path(path).name)


def _no_setup() -> None:
    pass


def replay_dataset(dataset: Path, workers: int = 1) -> Iterator[ReplayResult]:
    """Replay every task episode of `dataset`, in file order, on `workers` processes."""
    manifest = read_manifest(dataset)
    condition = str(manifest.get("plan", {}).get("condition", "nominal")) if isinstance(manifest.get("plan"), dict) else "nominal"
    jobs = [(str(path), condition) for path in episode_files(dataset)]
    if not jobs:
        raise UserInputError(f"{dataset} holds no episodes to replay")
    results = map(_replay_file, jobs) if workers <= 1 else ordered_map(_replay_file, jobs, workers=workers, initializer=_no_setup)
    for result in results:
        if result is not None:
            yield result


def _counts(values: Iterable[str]) -> dict[str, int]:
    counted: dict[str, int] = {}
    for value in values:
        counted[value] = counted.get(value, 0) + 1
    return dict(sorted(counted.items()))


def summarize(results: Sequence[ReplayResult]) -> dict[str, Any]:
    """`{"episodes", "success_rate", "tasks": {task: {"episodes", "success_rate", "failure_causes",
    "diagnostics"[, "by_gripper_markers"]}}}`: rates are fractions; `failure_causes` counts the
    task's causes ("not-done": the recording ended without success or failure); `diagnostics`
    counts what the module docstring lists; a LILA import also gets the success per marker quality."""
    tasks: dict[str, Any] = {}
    for task in sorted({r.task for r in results}):
        mine = [r for r in results if r.task == task]
        causes = _counts(r.failure_cause for r in mine if r.failure_cause is not None)
        distances = [r.grasp_distance_m for r in mine if r.grasp_distance_m is not None]
        tasks[task] = {
            "episodes": len(mine),
            "success_rate": round(sum(r.success for r in mine) / len(mine), 4),
            "failure_causes": causes,
            "diagnostics": {
                "gripper_never_closed": sum(not r.gripper_closed for r in mine),
                "closed_but_never_grasped": sum(r.gripper_closed and not r.grasped for r in mine),
                "grasp_distance_median_m": round(float(np.median(distances)), 4) if distances else None,
                "joint_limit_clipped_episodes": sum(r.joint_limit_clipped > 0 for r in mine),
                "workspace_clipped_episodes": sum(r.workspace_clipped > 0 for r in mine),
                "speed_clipped_episodes": sum(r.speed_clipped > 0 for r in mine),
                "slowdown_median": round(float(np.median([r.slowdown for r in mine])), 2),
                "outside_fr3_joint_range_episodes": sum(r.joint_range_excess_rad > 0 for r in mine),
                "first_contacts": _counts(r.first_contact for r in mine if r.first_contact is not None),
            },
        }
        markers = [r for r in mine if r.gripper_markers is not None]
        if markers:  # a LILA import: the outcome by the quality of its "<GRIP>" markers
            tasks[task]["by_gripper_markers"] = {
                quality: {"episodes": len(group), "success_rate": round(sum(r.success for r in group) / len(group), 4)}
                for quality in ("consistent", "suspect", "none")
                if (group := [r for r in markers if r.gripper_markers == quality])
            }
    return {
        "episodes": len(results),
        "success_rate": round(sum(r.success for r in results) / len(results), 4) if results else 0.0,
        "tasks": tasks,
    }
