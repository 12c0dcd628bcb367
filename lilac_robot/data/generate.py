"""Generate a simulated dataset: scripted-expert task demonstrations plus correction demonstrations.

The work is split into jobs, one per task demonstration. A job

1. lays out a fresh scene (`World.reset(scene_seed)`), lets `ScriptedExpert(task)` drive the arm
   through `SafetyFilter(SimRobot)` at 10 Hz until it is done (or `max_task_steps`), snapshotting
   the full physics state (`World.get_state`) before every command; a demonstration that fails is
   retried on a new scene (`max_attempts` scenes in all), and kept flagged if none succeeds;
2. then, for each correction assigned to it, restores a snapshot sampled uniformly among the steps
   where that correction may start (`corrections.can_start`: any step for a pure correction, a
   step holding the bowl / the cup for `lower-bowl` / `tilt-cup`) and records 1-2 s of the
   correction's motion (`corrections.CorrectionMotion`), so corrections are seen in many states.
   A motion the safety filter had to clip at the workspace boundary is discarded and another
   start state drawn.

Perturbed demonstrations (`perturb` > 0): the expert's motion is pushed off its path in bursts
(`data/perturbation.py`); the burst steps are stored as `metadata["perturbed_steps"]` and training
leaves them out.

Corrections are spread round-robin over the demonstrations that can host them. Every episode
gets `utterances_per_episode` phrasings of its intent (`data.annotations`). All randomness of a
job comes from numpy generators seeded with (seed, task index, demonstration index), so a dataset
is the same for any number of worker processes; jobs are written in plan order.

Interruptions. The manifest says `"complete": false` until the last job is written, and after each
job it records `progress` ({"jobs", "episodes"} written so far). `resume_dataset` (`lilac data
generate --resume`) deletes the episodes of the job that was cut short and continues with it;
since every job is seeded on its own, the finished dataset is the one an uninterrupted run writes.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Generator, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lilac_robot.data.annotations import load_phrasings, sample_utterances
from lilac_robot.data.corrections import HELD_OBJECT, can_start, sample_motion
from lilac_robot.data.dataset import EpisodeWriter, episode_files, is_complete, read_manifest
from lilac_robot.data.episode_file import read_episode_file
from lilac_robot.data.episode import Episode
from lilac_robot.data.recording import episode_from_observations
from lilac_robot.errors import UserInputError
from lilac_robot.folders import make_new_folder
from lilac_robot.intents import intent_kind
from lilac_robot.interrupts import deferred_interrupt
from lilac_robot.data.generation_plan import DemoJob, GenerationPlan, plan_jobs, scene_seed
from lilac_robot.data.perturbation import Perturbation
from lilac_robot.processes import ordered_map
from lilac_robot.resources import cap_workers, require_disk
from lilac_robot.robot.base import Observation
from lilac_robot.world.objects import TRACKED_OBJECTS

MAX_START_ATTEMPTS = 6
MIN_CORRECTION_STEPS = 5


@dataclass
class _Snapshot:
    """What the generator needs to restart from one step of a demonstration."""

    state: np.ndarray
    observation: Observation
    gripper: float
    held_object: str | None


class _Worker:
    """Owns one MuJoCo `World` and runs jobs on it (one per process)."""

    def __init__(self, plan: GenerationPlan) -> None:
        from lilac_robot.world.scene import World

        self.plan = plan
        self.world = World(0, plan.condition, plan.tasks[0])  # `lila` lays out per task; each job's reset picks its own
        self.phrasings = load_phrasings()
        self.period_s = 1.0 / plan.control_rate_hz

    def _robot(self, task: str | None):
        """(SimRobot, SafetyFilter around it) on this worker's world; the SimRobot evaluates `task`."""
        from lilac_robot.robot.safety import SafetyFilter
        from lilac_robot.robot.sim import SimRobot

        sim = SimRobot(self.world, control_rate_hz=self.plan.control_rate_hz, task=task)
        return sim, SafetyFilter(sim)

    def run(self, job: DemoJob) -> list[Episode]:
        rng = np.random.default_rng([self.plan.seed, job.task_index, job.demo_index])
        demo, snapshots, seed = self._demonstration(job, rng)
        episodes = [demo]
        for intent in job.corrections:
            correction = self._correction(intent, job, snapshots, seed, rng)
            if correction is not None:
                episodes.append(correction)
        return episodes

    def _demonstration(self, job: DemoJob, rng: np.random.Generator) -> tuple[Episode, list[_Snapshot], int]:
        from lilac_robot.data.expert import ScriptedExpert

        for attempt in range(self.plan.max_attempts):
            seed = scene_seed(self.plan, job, attempt)
            sim, robot = self._robot(job.task)
            observation = robot.reset(seed)
            expert = ScriptedExpert(job.task)
            expert.reset(observation)
            perturbation = Perturbation(
                self.plan.perturb,
                self.plan.control_rate_hz,
                np.random.default_rng([self.plan.seed, job.task_index, job.demo_index, attempt, 1]),
            )
            observations, grippers, snapshots, phases = [observation], [], [], []
            gripper = 0.0
            for step in range(self.plan.max_task_steps):
                snapshots.append(_Snapshot(self.world.get_state(), observation, gripper, self.world.grasp.held_object))
                command = expert.act(observation)
                if expert.done:
                    break
                phases.append(str(expert.phase))
                gripper = float(command.gripper)
                push = perturbation.twist(step, phases[-1])
                robot.command(command.twist_base if push is None else np.asarray(command.twist_base) + push, gripper)
                grippers.append(gripper)
                observation = robot.observe()
                observations.append(observation)
                if sim.task_status.failure_cause is not None:
                    break
            status = sim.task_status
            success = bool(status.success)
            if success or attempt == self.plan.max_attempts - 1:
                break
        grippers.append(gripper)
        metadata: dict[str, object] = {
            "kind": "task",
            "demo_index": job.demo_index,
            "attempt": attempt,
            "success": success,
            "failure_cause": status.failure_cause,
            "phase_starts": _phase_starts(phases),
            "perturbed_steps": perturbation.bursts,
        }
        episode = episode_from_observations(
            observations,
            grippers,
            intent=job.task,
            source="expert",
            control_rate_hz=self.plan.control_rate_hz,
            object_names=TRACKED_OBJECTS,
            utterances=sample_utterances(self.phrasings, job.task, self.plan.utterances_per_episode, rng),
            seed=seed,
            metadata=metadata,
        )
        return episode, snapshots, seed

    def _correction(self, intent: str, job: DemoJob, snapshots: list[_Snapshot], seed: int, rng: np.random.Generator) -> Episode | None:
        candidates = [i for i, s in enumerate(snapshots) if can_start(intent, s.observation, s.held_object)]
        for _ in range(MAX_START_ATTEMPTS if candidates else 0):
            start = int(rng.choice(candidates))
            snapshot = snapshots[start]
            motion = sample_motion(intent, job.task, rng)
            self.world.set_state(snapshot.state)
            _, robot = self._robot(None)
            observations = [robot.observe()]
            for _ in range(int(round(motion.duration_s * self.plan.control_rate_hz))):
                twist = motion.twist_base(observations[-1], self.period_s)
                if twist is None:
                    break
                robot.command(twist, snapshot.gripper)
                observations.append(robot.observe())
            commands = len(observations) - 1
            if commands < MIN_CORRECTION_STEPS or robot.counters.workspace_clipped:
                continue
            if intent in HELD_OBJECT and self.world.grasp.held_object != HELD_OBJECT[intent]:
                continue  # dropped the object during the motion: not a demonstration of this correction
            metadata: dict[str, object] = {
                "kind": intent_kind(intent),
                "source_task": job.task,
                "demo_index": job.demo_index,
                "start_step": start,
                "speed": motion.speed,
                "speed_unit": "rad/s" if intent in ("twist-left", "twist-right", "tilt-cup") else "m/s",
                "duration_s": commands / self.plan.control_rate_hz,
                "held_object": snapshot.held_object,
            }
            if motion.pour_target is not None:
                metadata["pour_target"] = motion.pour_target
            return episode_from_observations(
                observations,
                [snapshot.gripper] * len(observations),
                intent=intent,
                source="expert",
                control_rate_hz=self.plan.control_rate_hz,
                object_names=TRACKED_OBJECTS,
                utterances=sample_utterances(self.phrasings, intent, self.plan.utterances_per_episode, rng),
                seed=seed,
                metadata=metadata,
                keep_last=False,
            )
        return None


def _phase_starts(phases: Sequence[str]) -> list[list[object]]:
    """[[step, phase], ...] at each step where the expert's phase changes."""
    return [[step, phase] for step, phase in enumerate(phases) if step == 0 or phase != phases[step - 1]]


_process_worker: _Worker | None = None


def _init_process(plan: GenerationPlan) -> None:
    global _process_worker
    _process_worker = _Worker(plan)


def _run_in_process(job: DemoJob) -> list[Episode]:
    assert _process_worker is not None
    return _process_worker.run(job)


def run_jobs(plan: GenerationPlan, jobs: Iterable[DemoJob], workers: int) -> Generator[list[Episode], None, None]:
    """Each job's episodes, in job order, computed by `workers` processes (1: in this process)."""
    if workers <= 1:
        worker = _Worker(plan)
        for job in jobs:
            yield worker.run(job)
        return
    yield from ordered_map(_run_in_process, jobs, workers=workers, initializer=_init_process, initargs=(plan,))


DESCRIPTION = "scripted-expert demonstrations and corrections"


def _manifest_fields(plan: GenerationPlan) -> dict[str, Any]:
    return {
        "source": "expert",
        "seed": plan.seed,
        "tasks": list(plan.tasks),
        "plan": dataclasses.asdict(plan),
        "complete": False,
        "progress": {"jobs": 0, "episodes": 0},
    }


def generate_dataset(plan: GenerationPlan, out: Path, *, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Generate `plan` into the new dataset folder `out`; returns counts of what was written.

    Everything is checked first (the plan, the disk space, that `out` is new; the folder is created
    exclusively). Episodes are written as their jobs finish; after Ctrl-C (KeyboardInterrupt,
    re-raised) the folder holds every episode finished so far, is a valid dataset marked
    incomplete, and `resume_dataset` completes it.
    """
    plan.validate()
    require_disk(
        Path(out).parent,
        plan.minimum_bytes(),
        f"a dataset of {plan.episodes_planned()} episodes",
        "plan fewer demonstrations or choose a disk with more room",
    )
    make_new_folder(Path(out))
    with EpisodeWriter(out, TRACKED_OBJECTS, description=DESCRIPTION, manifest_extra=_manifest_fields(plan)) as writer:
        return _write_jobs(plan, writer, 0, workers, progress)


def resume_dataset(out: Path, *, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Complete the dataset `out` that an interrupted `generate_dataset` left (module docstring);
    counts of what this call wrote, with "already_complete" True when there was nothing to do."""
    read_manifest(out)  # a dataset at all, before the writer would create anything
    with EpisodeWriter(out, TRACKED_OBJECTS) as writer:
        manifest = read_manifest(out)
        try:
            if manifest.get("source") != "expert":
                raise KeyError("source")
            plan = GenerationPlan(**{**manifest["plan"], "tasks": tuple(manifest["plan"]["tasks"])})
            done_jobs, done_episodes = (
                int(manifest.get("progress", {}).get("jobs", 0)),
                int(manifest.get("progress", {}).get("episodes", 0)),
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            raise UserInputError(
                f"{out} was not written by lilac data generate (its manifest has no generation plan), so it cannot be resumed"
            ) from None
        if is_complete(manifest):
            return {"episodes": 0, "tasks": 0, "failed_tasks": 0, "corrections": 0, "corrections_skipped": 0, "already_complete": True}
        plan.validate()
        jobs = plan_jobs(plan)
        if not 0 <= done_jobs <= len(jobs) or not 0 <= done_episodes <= writer.next_index:
            raise UserInputError(
                f"{out}'s manifest records progress {manifest.get('progress')} that its files do not match; it cannot be resumed"
            )
        cut_short = episode_files(out)[done_episodes:]
        if cut_short and (done_jobs == len(jobs) or not all(_belongs_to(read_episode_file(f), jobs[done_jobs]) for f in cut_short)):
            raise UserInputError(
                f"{out} holds episodes after its recorded progress that its plan did not write (added by lilac record?); "
                "it cannot be resumed without deleting them"
            )
        writer.truncate(done_episodes)  # the episodes of the job that was cut short
        return _write_jobs(plan, writer, done_jobs, workers, progress)


def _belongs_to(episode: Episode, job: DemoJob) -> bool:
    """True if `episode` is the demonstration or one of the corrections `job` records (metadata of `_Worker`)."""
    task = episode.metadata.get("source_task", episode.intent)
    return episode.source == "expert" and task == job.task and episode.metadata.get("demo_index") == job.demo_index


def _write_jobs(plan: GenerationPlan, writer: EpisodeWriter, start: int, workers: int | None, progress: bool) -> dict[str, Any]:
    """Run the plan's jobs from `start` on and write them in order, recording progress after each."""
    from tqdm import tqdm

    jobs = plan_jobs(plan)
    indices = range(start, len(jobs))
    planned = sum(1 + len(jobs[i].corrections) for i in indices)
    counts = {"episodes": 0, "tasks": 0, "failed_tasks": 0, "corrections": 0, "corrections_skipped": 0, "already_complete": False}
    results = run_jobs(plan, (jobs[i] for i in indices), cap_workers(workers, len(indices)))
    with (
        deferred_interrupt() as interrupt,
        contextlib.closing(results),
        tqdm(total=planned, desc="generating episodes", unit="episode", disable=not progress) as bar,
    ):
        for index, episodes in zip(indices, results, strict=True):
            job = jobs[index]
            for episode in episodes:
                writer.write(episode)
            writer.update_manifest(progress={"jobs": index + 1, "episodes": writer.next_index})
            demo = episodes[0]
            counts["tasks"] += 1
            counts["failed_tasks"] += not demo.metadata["success"]
            counts["corrections"] += len(episodes) - 1
            counts["corrections_skipped"] += len(job.corrections) - (len(episodes) - 1)
            counts["episodes"] += len(episodes)
            bar.update(1 + len(job.corrections))
            interrupt.check()
    writer.update_manifest(complete=True)
    return counts
