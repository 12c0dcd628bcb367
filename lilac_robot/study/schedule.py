# Exercised by tests/test_study_design.py
"""What one participant does, in order: per condition, practice, then the scored trials, then the questionnaire.

    for each condition, in the participant's order (`order.condition_order`):
        practice        `practice_s` seconds with that condition (episodes follow one another on
                        new scenes until the time is used; logged, not scored; absent at 0 s)
        trial ...       for each assigned task, scene condition and trial number: one scored episode
        questionnaire   the protocol's items about that condition

Task assignment. The protocol's task pool is shuffled once from the seed; participant i gets
`tasks_per_participant` consecutive tasks of it starting at i * tasks_per_participant (cyclically),
so tasks are assigned equally often whenever the participants fill whole cycles of the pool.

Scenes. A trial's scene seed is drawn from (protocol seed, participant index, task, scene
condition, trial number) and not from the condition: every condition of one participant faces the
same scenes, so comparisons between conditions are paired (as `lilac eval` pairs methods).
Practice episodes draw from a stream of their own, so practice never shows a trial's scene.

Files. A step's records live in the participant's folder under `Step.name`
(`<position>-<condition>/practice`, `.../trial-<task>-<scene>-<number>`, `.../questionnaire`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS
from lilac_robot.intents import TASK_IDS
from lilac_robot.study.order import condition_order
from lilac_robot.study.protocol import StudyProtocol
from lilac_robot.world.layout import CONDITIONS as SCENE_LAYOUTS

TASK_STREAM: Final[int] = 2
TRIAL_SCENE_STREAM: Final[int] = 3
PRACTICE_SCENE_STREAM: Final[int] = 4


@dataclass(frozen=True)
class Step:
    """One step of a participant's schedule; `position` is the condition's place in their order (1-based)."""

    kind: str  # "practice" | "trial" | "questionnaire"
    position: int
    condition: str
    task: str
    scene: str
    number: int = 0
    seed: int = 0

    @property
    def folder(self) -> str:
        """The participant's sub-folder of this condition."""
        return f"{self.position}-{self.condition}"

    @property
    def name(self) -> str:
        """The step's file stem inside the participant's folder (module docstring)."""
        if self.kind == "trial":
            return f"{self.folder}/trial-{self.task}-{self.scene}-{self.number}"
        return f"{self.folder}/{self.kind}"


def scene_layout(scene: str) -> str:
    """The layout a scene condition lays out: its own when the world knows it (nominal, shifted,
    ...), else nominal ("ambiguous" differs in the first instruction, not in the scene)."""
    return scene if scene in SCENE_LAYOUTS else "nominal"


def _draw(*entropy: int) -> int:
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


def assigned_tasks(protocol: StudyProtocol, participant_index: int) -> tuple[str, ...]:
    """The tasks participant `participant_index` does (module docstring)."""
    pool = protocol.tasks
    rng = np.random.default_rng(np.random.SeedSequence([protocol.seed, TASK_STREAM]))
    shuffled = [pool[i] for i in rng.permutation(len(pool))]
    start = participant_index * protocol.tasks_per_participant
    return tuple(shuffled[(start + j) % len(pool)] for j in range(protocol.tasks_per_participant))


def trial_seed(protocol: StudyProtocol, participant_index: int, task: str, scene: str, number: int) -> int:
    """The scene seed of a trial: the same for every condition (module docstring)."""
    return _draw(protocol.seed, TRIAL_SCENE_STREAM, participant_index, TASK_IDS.index(task), EVALUATION_CONDITIONS.index(scene), number)


def practice_seed(protocol: StudyProtocol, participant_index: int, position: int, episode: int) -> int:
    """The scene seed of practice episode `episode` (1-based) before the condition at `position`."""
    return _draw(protocol.seed, PRACTICE_SCENE_STREAM, participant_index, position, episode)


def participant_schedule(protocol: StudyProtocol, participant_index: int) -> tuple[Step, ...]:
    """Every step of participant `participant_index`, in order (module docstring)."""
    tasks = assigned_tasks(protocol, participant_index)
    order = condition_order(protocol.conditions, protocol.order, protocol.seed, participant_index)
    steps: list[Step] = []
    for position, condition in enumerate(order, start=1):
        if protocol.practice_s > 0:
            steps.append(Step("practice", position, condition, tasks[0], protocol.scenes[0]))
        for task in tasks:
            for scene in protocol.scenes:
                for number in range(1, protocol.trials_per_condition + 1):
                    steps.append(
                        Step(
                            "trial", position, condition, task, scene, number, trial_seed(protocol, participant_index, task, scene, number)
                        )
                    )
        steps.append(Step("questionnaire", position, condition, tasks[0], protocol.scenes[0]))
    return tuple(steps)
