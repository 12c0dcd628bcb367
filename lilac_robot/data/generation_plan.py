# Exercised by tests/test_faults_arguments.py, tests/test_faults_files.py
"""What `lilac data generate` makes: the `GenerationPlan` (its settings and their limits) and the
`JobPlan`, one `DemoJob` per task demonstration with the corrections it hosts, computed on demand.

Corrections are spread round-robin over the demonstrations that can host them (an in-between
correction only over the tasks whose demonstrations hold its object, `IN_BETWEEN_SOURCE_TASKS`).
A job's scene seed is derived from (seed, task index, demonstration index, attempt), so any job
can be recomputed alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.intents import CORRECTION_IDS, TASK_IDS
from lilac_robot.world.layout import CONDITIONS
from lilac_robot.world.tasks import POUR_TASK_IDS

# In-between corrections and the tasks whose demonstrations hold their object.
IN_BETWEEN_SOURCE_TASKS: dict[str, tuple[str, ...]] = {"lower-bowl": ("pick-cereal",), "tilt-cup": POUR_TASK_IDS}
DEFAULT_PERTURB = 0.0
# Documented maxima of the counts (docs/cli.md); the disk check below usually binds first.
MAX_DEMOS_PER_TASK = 10_000
MAX_CORRECTIONS_PER_INTENT = 20_000
MAX_UTTERANCES_PER_EPISODE = 100
# Lower bounds of an episode file's size, bytes (measured: a task demonstration is 50-100 kB, a
# correction 16-20 kB), for refusing a plan the disk surely cannot hold.
MIN_TASK_EPISODE_BYTES = 40_000
MIN_CORRECTION_EPISODE_BYTES = 10_000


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
    condition: str = "nominal"

    def validate(self) -> None:
        """One sentence (naming the `lilac data generate` option) per setting out of range."""
        unknown = [t for t in self.tasks if t not in TASK_IDS]
        if unknown or not self.tasks:
            raise UserInputError(f"unknown task id {unknown[0] if unknown else ''!r}; choose 'all' or any of: {', '.join(TASK_IDS)}")
        for option, value, low, high in (
            ("demos-per-task", self.demos_per_task, 1, MAX_DEMOS_PER_TASK),
            ("corrections-per-intent", self.corrections_per_intent, 0, MAX_CORRECTIONS_PER_INTENT),
            ("utterances-per-episode", self.utterances_per_episode, 1, MAX_UTTERANCES_PER_EPISODE),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise UserInputError(f"--{option} must be a whole number from {low} to {high}, got {value}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise UserInputError(f"--seed must be a non-negative whole number, got {self.seed}")
        if not 0.0 <= self.perturb < 1.0:
            raise UserInputError(f"--perturb is a fraction of steps in [0, 1), got {self.perturb}; use e.g. 0.2, or 0 for none")
        if self.condition not in CONDITIONS:
            raise UserInputError(f"--condition must be one of {', '.join(CONDITIONS)}, got {self.condition!r}")

    def episodes_planned(self) -> int:
        """Task demonstrations plus corrections the plan asks for."""
        return len(self.tasks) * self.demos_per_task + self.corrections_per_intent * len(self.correction_intents())

    def minimum_bytes(self) -> int:
        """A lower bound of the dataset's size on disk."""
        return (
            len(self.tasks) * self.demos_per_task * MIN_TASK_EPISODE_BYTES
            + self.corrections_per_intent * len(self.correction_intents()) * MIN_CORRECTION_EPISODE_BYTES
        )

    def correction_intents(self) -> tuple[str, ...]:
        """The pure corrections, plus each in-between one whose source task is planned."""
        in_between = tuple(i for i, sources in IN_BETWEEN_SOURCE_TASKS.items() if set(sources) & set(self.tasks))
        return CORRECTION_IDS + in_between


@dataclass(frozen=True)
class DemoJob:
    """One task demonstration and the corrections to record from its states."""

    task: str
    task_index: int
    demo_index: int
    corrections: tuple[str, ...]


class JobPlan(Sequence[DemoJob]):
    """The jobs of a plan in plan order (task-major), each computed when asked for, so a plan costs
    no memory however large. Corrections are dealt round-robin over the eligible demonstrations.

    Demonstrations are dealt interleaved across tasks (demo 0 of every task, then demo 1, ...) and
    the deal continues across intents (the next intent starts where the last one stopped), so every
    intent starts from every task's states whenever it has at least as many corrections as there
    are tasks. In numbers: intent k (of the plan's correction intents) deals its C corrections to
    the eligible positions (k C + m) mod E, m = 0..C-1, E = D x (eligible tasks); the demonstration
    of task rank r among the eligible tasks with index d sits at position p = d x (eligible tasks) + r,
    so it receives ceil((C - ((p - k C) mod E)) / E) of them (none when (p - k C) mod E >= C).
    """

    def __init__(self, plan: GenerationPlan) -> None:
        self.plan = plan
        self._intents = tuple(
            (intent, tuple(t for t, task in enumerate(plan.tasks) if task in IN_BETWEEN_SOURCE_TASKS.get(intent, plan.tasks)))
            for intent in plan.correction_intents()
        )

    def __len__(self) -> int:
        return len(self.plan.tasks) * self.plan.demos_per_task

    @overload
    def __getitem__(self, index: int) -> DemoJob: ...

    @overload
    def __getitem__(self, index: slice) -> list[DemoJob]: ...

    def __getitem__(self, index: int | slice) -> DemoJob | list[DemoJob]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not -len(self) <= index < len(self):
            raise IndexError(index)
        task_position, demo_index = divmod(index % len(self), self.plan.demos_per_task)
        count = self.plan.corrections_per_intent
        corrections: list[str] = []
        for k, (intent, eligible_tasks) in enumerate(self._intents):
            if task_position not in eligible_tasks:
                continue
            eligible = self.plan.demos_per_task * len(eligible_tasks)
            offset = (demo_index * len(eligible_tasks) + eligible_tasks.index(task_position) - k * count) % eligible
            if offset < count:
                corrections += [intent] * ((count - 1 - offset) // eligible + 1)
        task = self.plan.tasks[task_position]
        return DemoJob(task, TASK_IDS.index(task), demo_index, tuple(corrections))


def plan_jobs(plan: GenerationPlan) -> JobPlan:
    """The jobs of `plan` (`JobPlan`)."""
    return JobPlan(plan)


def scene_seed(plan: GenerationPlan, job: DemoJob, attempt: int) -> int:
    """The non-negative scene seed of one attempt at one job's demonstration."""
    return int(np.random.SeedSequence([plan.seed, job.task_index, job.demo_index, attempt]).generate_state(1)[0])
