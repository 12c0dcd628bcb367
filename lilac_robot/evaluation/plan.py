# Exercised by tests/test_evaluation_runner.py, tests/test_aggregation.py
"""What an evaluation runs: the grid of episodes and the seeds that make each one repeatable.

Episode i (0-based) of a (method, task, condition) cell uses scene seed `base_seed + i`, the user
`profiles.profile_for_episode(users, i)` (round-robin over the population), and a user noise seed
derived from (scene seed, task, condition, user) only. Methods therefore face the same scenes and
the same user with the same noise: comparisons between methods are paired.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from lilac_robot.intents import TASK_IDS

GENERALISATION_CONDITIONS: tuple[str, ...] = ("nominal", "shifted", "ambiguous")
"""For runs trained on nominal scenes: what `--condition all` means."""
EVALUATION_CONDITIONS: tuple[str, ...] = GENERALISATION_CONDITIONS + ("fixed", "lila")
"""`fixed` evaluates runs trained on fixed-layout data (`lilac data generate --condition fixed`);
`lila` in the twin of the LILA workspace (`world.layout`: each task's arrangement in the public
LILA demonstrations)."""
USER_GROUP_NAMES: tuple[str, ...] = ("oracle", "population")


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: which method, task, condition, user group, index and scene seed."""

    method: str
    task: str
    condition: str
    users: str
    episode_index: int
    seed: int

    @property
    def world_condition(self) -> str:
        """The scene distribution: `shifted`, `fixed` or `lila` scenes for those conditions, nominal ones otherwise."""
        return self.condition if self.condition in ("shifted", "fixed", "lila") else "nominal"

    @property
    def user_seed(self) -> int:
        """Seed of the user's random choices; independent of the method (paired comparisons)."""
        entropy = [self.seed, TASK_IDS.index(self.task), EVALUATION_CONDITIONS.index(self.condition), USER_GROUP_NAMES.index(self.users)]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])


class EpisodePlan(Sequence[EpisodeSpec]):
    """Every episode of the grid, ordered condition -> method -> task -> index, each spec computed
    when asked for (a grid costs no memory however many episodes it has)."""

    def __init__(
        self, methods: tuple[str, ...], tasks: tuple[str, ...], conditions: tuple[str, ...], users: str, episodes: int, base_seed: int = 0
    ) -> None:
        self.methods, self.tasks, self.conditions = methods, tasks, conditions
        self.users, self.episodes, self.base_seed = users, episodes, base_seed

    def __len__(self) -> int:
        return len(self.conditions) * len(self.methods) * len(self.tasks) * self.episodes

    @overload
    def __getitem__(self, position: int) -> EpisodeSpec: ...

    @overload
    def __getitem__(self, position: slice) -> list[EpisodeSpec]: ...

    def __getitem__(self, position: int | slice) -> EpisodeSpec | list[EpisodeSpec]:
        if isinstance(position, slice):
            return [self[i] for i in range(*position.indices(len(self)))]
        if not -len(self) <= position < len(self):
            raise IndexError(position)
        rest, index = divmod(position % len(self), self.episodes)
        rest, task = divmod(rest, len(self.tasks))
        condition, method = divmod(rest, len(self.methods))
        return EpisodeSpec(self.methods[method], self.tasks[task], self.conditions[condition], self.users, index, self.base_seed + index)


def plan_episodes(
    methods: tuple[str, ...], tasks: tuple[str, ...], conditions: tuple[str, ...], users: str, episodes: int, base_seed: int = 0
) -> EpisodePlan:
    """Every episode of the grid (`EpisodePlan`)."""
    return EpisodePlan(methods, tasks, conditions, users, episodes, base_seed)
