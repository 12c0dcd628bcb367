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

Perturbed demonstrations (DART for latent actions, after Laskey et al. 2017). With
`perturb` = f > 0, the expert's executed motion is pushed off its path in short bursts: while the
expert is in a free-space phase (`PERTURB_PHASES`: nothing in or near the fingers can be knocked
over), a burst starts at each step between bursts with probability f / ((1 - f) L), L the mean
burst length in steps, lasts
U(`PERTURB_BURST_S`) s and adds a constant twist n to the expert's command,

    n = (s * u, 0, 0, w)      s ~ U(PERTURB_SPEED_M_S) m/s, u a uniform unit vector in R^3,
                              w ~ U(-PERTURB_YAW_RAD_S, PERTURB_YAW_RAD_S) rad/s about base z,

so on average a fraction f of the free-space steps are perturbed (bursts of mean L steps
separated by gaps of mean 1/p steps). The expert re-plans from every observation, so the steps after a burst are its recovery from an off-path state: exactly the
states a person steering a 2-D control space drifts into, which the unperturbed demonstrations
never visit. The burst steps themselves show the push, not the expert: their row indices are
stored as `metadata["perturbed_steps"]` ([[start, stop), ...]) and training leaves them out
(`models.samples`). Perturbation draws come from their own generator, so `perturb = 0` gives
exactly the unperturbed dataset.

Corrections are spread round-robin over the demonstrations that can host them. Every episode
gets `utterances_per_episode` phrasings of its intent (`data.annotations`). All randomness of a
job comes from numpy generators seeded with (seed, task index, demonstration index), so a dataset
is the same for any number of worker processes; jobs are written in plan order.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lilac_robot.data.annotations import load_phrasings, sample_utterances
from lilac_robot.data.corrections import HELD_OBJECT, POUR_TARGET, can_start, sample_motion
from lilac_robot.data.dataset import EpisodeWriter
from lilac_robot.data.episode import Episode
from lilac_robot.data.recording import episode_from_observations
from lilac_robot.intents import CORRECTION_IDS, TASK_IDS, intent_kind
from lilac_robot.interrupts import deferred_interrupt
from lilac_robot.robot.base import Observation
from lilac_robot.world.objects import TRACKED_OBJECTS

# In-between corrections and the tasks whose demonstrations hold their object.
IN_BETWEEN_SOURCE_TASKS: dict[str, tuple[str, ...]] = {"lower-bowl": ("pick-cereal",), "tilt-cup": tuple(POUR_TARGET)}
MAX_START_ATTEMPTS = 6
MIN_CORRECTION_STEPS = 5
PERTURB_PHASES: tuple[str, ...] = ("approach", "lift", "transport")
PERTURB_BURST_S: tuple[float, float] = (0.3, 0.8)
PERTURB_SPEED_M_S: tuple[float, float] = (0.04, 0.10)
PERTURB_YAW_RAD_S = 0.3
DEFAULT_PERTURB = 0.0


@dataclass(frozen=True)
class GenerationPlan:
    """What to generate. Counts per task / per correction intent; times in s; rate in Hz."""

    tasks: tuple[str, ...] = TASK_IDS
    demos_per_task: int = 10
    corrections_per_intent: int = 20
    utterances_per_episode: int = 4
    seed: int = 0
    control_rate_hz: float = 10.0
    max_task_steps: int = 900
    max_attempts: int = 2
    perturb: float = DEFAULT_PERTURB

    def correction_intents(self) -> tuple[str, ...]:
        """The pure corrections, plus each in-between one whose source task is planned."""
        in_between = tuple(i for i, sources in IN_BETWEEN_SOURCE_TASKS.items() if set(sources) & set(self.tasks))
        return CORRECTION_IDS + in_between


class Perturbation:
    """The burst schedule of the module docstring for one demonstration attempt."""

    def __init__(self, fraction: float, control_rate_hz: float, rng: np.random.Generator) -> None:
        mean_burst_steps = 0.5 * sum(PERTURB_BURST_S) * control_rate_hz
        self.start_probability = min(1.0, fraction / ((1.0 - fraction) * mean_burst_steps)) if fraction > 0 else 0.0
        self.control_rate_hz = control_rate_hz
        self.rng = rng
        self.remaining_steps = 0
        self.twist_base = np.zeros(6)
        self.bursts: list[list[int]] = []

    def twist(self, step: int, phase: str) -> np.ndarray | None:
        """The push (m/s, rad/s, base frame) to add at `step`, or None when there is none."""
        if self.remaining_steps == 0 and phase in PERTURB_PHASES and self.rng.random() < self.start_probability:
            self.remaining_steps = max(1, int(round(self.rng.uniform(*PERTURB_BURST_S) * self.control_rate_hz)))
            direction = self.rng.normal(size=3)
            direction /= max(float(np.linalg.norm(direction)), 1e-9)
            linear = self.rng.uniform(*PERTURB_SPEED_M_S) * direction
            self.twist_base = np.concatenate([linear, [0.0, 0.0, self.rng.uniform(-PERTURB_YAW_RAD_S, PERTURB_YAW_RAD_S)]])
            self.bursts.append([step, step])
        if self.remaining_steps == 0:
            return None
        self.remaining_steps -= 1
        self.bursts[-1][1] = step + 1
        return self.twist_base


@dataclass(frozen=True)
class DemoJob:
    """One task demonstration and the corrections to record from its states."""

    task: str
    task_index: int
    demo_index: int
    corrections: tuple[str, ...]


def plan_jobs(plan: GenerationPlan) -> list[DemoJob]:
    """Jobs in plan order (task-major), corrections dealt round-robin over eligible demonstrations.

    Demonstrations are dealt interleaved across tasks and the deal continues across intents (the
    next intent starts where the last one stopped), so every intent starts from every task's states
    whenever it has at least as many corrections as there are tasks."""
    demos = [(task, TASK_IDS.index(task), d) for task in plan.tasks for d in range(plan.demos_per_task)]
    assigned: list[list[str]] = [[] for _ in demos]
    dealt = 0
    for intent in plan.correction_intents():
        sources = IN_BETWEEN_SOURCE_TASKS.get(intent, plan.tasks)
        # Interleaved (demo 0 of every task, then demo 1, ...) so each intent visits every task.
        eligible = sorted((i for i, (task, _, _) in enumerate(demos) if task in sources), key=lambda i: (demos[i][2], i))
        for _ in range(plan.corrections_per_intent):
            assigned[eligible[dealt % len(eligible)]].append(intent)
            dealt += 1
    return [DemoJob(task, ti, d, tuple(c)) for (task, ti, d), c in zip(demos, assigned, strict=True)]


def scene_seed(plan: GenerationPlan, job: DemoJob, attempt: int) -> int:
    """The non-negative scene seed of one attempt at one job's demonstration."""
    return int(np.random.SeedSequence([plan.seed, job.task_index, job.demo_index, attempt]).generate_state(1)[0])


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
        self.world = World(0)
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
            perturbation = Perturbation(self.plan.perturb, self.plan.control_rate_hz,
                                        np.random.default_rng([self.plan.seed, job.task_index, job.demo_index, attempt, 1]))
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
            observations, grippers, intent=job.task, source="expert", control_rate_hz=self.plan.control_rate_hz,
            object_names=TRACKED_OBJECTS, utterances=sample_utterances(self.phrasings, job.task, self.plan.utterances_per_episode, rng),
            seed=seed, metadata=metadata,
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
                observations, [snapshot.gripper] * len(observations), intent=intent, source="expert",
                control_rate_hz=self.plan.control_rate_hz, object_names=TRACKED_OBJECTS,
                utterances=sample_utterances(self.phrasings, intent, self.plan.utterances_per_episode, rng),
                seed=seed, metadata=metadata, keep_last=False,
            )
        return None


def _phase_starts(phases: Sequence[str]) -> list[list[object]]:
    """[[step, phase], ...] at each step where the expert's phase changes."""
    return [[step, phase] for step, phase in enumerate(phases) if step == 0 or phase != phases[step - 1]]


_process_worker: _Worker | None = None


def _init_process(plan: GenerationPlan) -> None:
    global _process_worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    _process_worker = _Worker(plan)


def _run_in_process(job: DemoJob) -> list[Episode]:
    assert _process_worker is not None
    return _process_worker.run(job)


def run_jobs(plan: GenerationPlan, jobs: Sequence[DemoJob], workers: int) -> Iterator[list[Episode]]:
    """Each job's episodes, in job order, computed by `workers` processes (1: in this process)."""
    if workers <= 1:
        worker = _Worker(plan)
        for job in jobs:
            yield worker.run(job)
        return
    context = multiprocessing.get_context("spawn")
    pool = context.Pool(workers, initializer=_init_process, initargs=(plan,))
    try:
        yield from pool.imap(_run_in_process, jobs)
        pool.close()
    finally:
        pool.terminate()
        pool.join()


def generate_dataset(plan: GenerationPlan, out: Path, *, workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Generate `plan` into the new dataset folder `out`; returns counts of what was written.

    Episodes are written as their jobs finish; after Ctrl-C (KeyboardInterrupt, re-raised) the
    folder holds every episode finished so far and is a valid dataset.
    """
    from tqdm import tqdm

    jobs = plan_jobs(plan)
    planned = len(jobs) + sum(len(j.corrections) for j in jobs)
    workers = min(workers or os.cpu_count() or 1, len(jobs))
    extra = {"source": "expert", "seed": plan.seed, "tasks": list(plan.tasks), "plan": dataclasses.asdict(plan)}
    counts = {"episodes": 0, "tasks": 0, "failed_tasks": 0, "corrections": 0, "corrections_skipped": 0}
    with EpisodeWriter(out, TRACKED_OBJECTS, description="scripted-expert demonstrations and corrections", manifest_extra=extra) as writer:
        results = run_jobs(plan, jobs, workers)
        with deferred_interrupt() as interrupt, contextlib.closing(results), tqdm(total=planned, desc="generating episodes", unit="episode", disable=not progress) as bar:
            for job, episodes in zip(jobs, results, strict=True):
                for episode in episodes:
                    writer.write(episode)
                demo = episodes[0]
                counts["tasks"] += 1
                counts["failed_tasks"] += not demo.metadata["success"]
                counts["corrections"] += len(episodes) - 1
                counts["corrections_skipped"] += len(job.corrections) - (len(episodes) - 1)
                counts["episodes"] += len(episodes)
                bar.update(1 + len(job.corrections))
                interrupt.check()
    return counts
