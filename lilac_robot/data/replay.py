"""Replay recorded episodes in simulation: `lilac data replay DATASET`.

Each task episode is laid out in its own recorded scene: a generated one by its seed (under the
dataset's condition), an imported LILA one by its twin (`data/lila_twin.demonstration_layout`).
The arm starts at rest at the recorded first joint positions q_0; then, for each recorded step t,
a joint-position servo on the recording: the joint velocity (q_{t+1} - r_t) / T that takes the
servo reference r_t to the next recorded joints in one control period T goes through
`SafetyFilter.command_joint_velocity` to `SimRobot`, whose reference moves on at it (so a command
the filter shortened is caught up on afterwards instead of leaving a lasting offset), with the
gripper command recorded for step t (for LILA, toggled at its "<GRIP>" markers). After the last
step the arm holds still for `SETTLE_S` with the last gripper command, so what was let go can come
to rest. The episode succeeds if the task's own physical check (`world/tasks.py`) passes before a
failure is found.

Replays are deterministic: physics, the filter and the layout depend on the episode alone.
Every result also records what the replay saw, to tell causes apart when one fails:
whether the gripper was ever commanded closed, whether the grasp assist ever held the carried
object, the TCP's distance to the carried object when the gripper first closed,
the largest joint tracking error, and how often the filter shortened a command.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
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
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.world.arm import gripper_closed
from lilac_robot.world.layout import Layout, sample_layout
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS

SETTLE_S: Final[float] = 3.0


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
    max_tracking_error_rad: float  # largest |q_measured - q_recorded| over the recorded steps
    joint_limit_clipped: int
    workspace_clipped: int
    speed_clipped: int
    gripper_markers: str | None  # a LILA import's marker quality (none, suspect, consistent); None otherwise


def episode_layout(episode: Episode, condition: str) -> Layout:
    """The recorded scene of `episode`: the LILA twin of an import, else the layout of its seed."""
    if episode.source == "lila-import":
        return demonstration_layout(episode)
    if episode.seed is None:
        raise UserInputError(f"an episode of {episode.intent} has no seed and is no LILA import, so its scene is unknown; it cannot be replayed")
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
    carried = TASK_SPECS[episode.intent].carried
    recorded = episode.joint_positions
    commands = episode.gripper_command
    grasped, grasp_distance, tracking = False, None, 0.0
    steps = recorded.shape[0] - 1
    settle = round(SETTLE_S * episode.control_rate_hz)
    for t in range(steps + settle):
        moving = t < steps
        reference = robot.observe().reference_joint_positions
        q_dot = (recorded[t + 1] - reference) * episode.control_rate_hz if moving else np.zeros(7)
        gripper = float(commands[min(t, steps)])
        if grasp_distance is None and gripper_closed(gripper):
            grasp_distance = _carried_distance(world, episode.intent)
        guarded.command_joint_velocity(q_dot, gripper)
        grasped |= world.grasp.held_object == carried
        if moving:
            tracking = max(tracking, float(np.max(np.abs(world.arm_joint_positions() - recorded[t + 1]))))
        status = robot.task_status
        if status is not None and status.done:
            break
    status = robot.task_status
    assert status is not None
    counters = guarded.counters
    return ReplayResult(
        file=file, task=episode.intent, success=status.success, failure_cause=None if status.success else (status.failure_cause or "not-done"),
        gripper_closed=bool(np.any(gripper_closed(commands))), grasped=grasped, grasp_distance_m=grasp_distance,
        max_tracking_error_rad=tracking, joint_limit_clipped=counters.joint_limit_clipped, workspace_clipped=counters.workspace_clipped,
        speed_clipped=counters.speed_clipped, gripper_markers=episode.metadata.get("gripper_markers"),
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


def summarize(results: Sequence[ReplayResult]) -> dict[str, Any]:
    """`{"episodes", "success_rate", "tasks": {task: {"episodes", "success_rate", "failure_causes",
    "diagnostics"[, "by_gripper_markers"]}}}`: rates are fractions; `failure_causes` counts the
    task's causes ("not-done": the recording ended without success or failure); `diagnostics`
    counts what the module docstring lists; a LILA import also gets the success per marker quality."""
    tasks: dict[str, Any] = {}
    for task in sorted({r.task for r in results}):
        mine = [r for r in results if r.task == task]
        causes: dict[str, int] = {}
        for r in mine:
            if r.failure_cause is not None:
                causes[r.failure_cause] = causes.get(r.failure_cause, 0) + 1
        distances = [r.grasp_distance_m for r in mine if r.grasp_distance_m is not None]
        tasks[task] = {
            "episodes": len(mine),
            "success_rate": round(sum(r.success for r in mine) / len(mine), 4),
            "failure_causes": dict(sorted(causes.items())),
            "diagnostics": {
                "gripper_never_closed": sum(not r.gripper_closed for r in mine),
                "closed_but_never_grasped": sum(r.gripper_closed and not r.grasped for r in mine),
                "grasp_distance_median_m": round(float(np.median(distances)), 4) if distances else None,
                "joint_limit_clipped_episodes": sum(r.joint_limit_clipped > 0 for r in mine),
                "workspace_clipped_episodes": sum(r.workspace_clipped > 0 for r in mine),
                "max_tracking_error_median_rad": round(float(np.median([r.max_tracking_error_rad for r in mine])), 4),
                "speed_clipped_episodes": sum(r.speed_clipped > 0 for r in mine),
            },
        }
        markers = [r for r in mine if r.gripper_markers is not None]
        if markers:  # a LILA import: the outcome by the quality of its "<GRIP>" markers
            tasks[task]["by_gripper_markers"] = {
                quality: {"episodes": len(group), "success_rate": round(sum(r.success for r in group) / len(group), 4)}
                for quality in ("consistent", "suspect", "none")
                if (group := [r for r in markers if r.gripper_markers == quality])
            }
    return {"episodes": len(results), "success_rate": round(sum(r.success for r in results) / len(results), 4) if results else 0.0, "tasks": tasks}

