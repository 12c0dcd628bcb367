"""What an evaluation runs: the grid of episodes and the seeds that make each one repeatable.

Episode i (0-based) of a (method, task, condition) cell uses scene seed `base_seed + i`, the user
`profiles.profile_for_episode(users, i)` (round-robin over the population), and a user noise seed
derived from (scene seed, task, condition, user) only. Methods therefore face the same scenes and
the same user with the same noise: comparisons between methods are paired.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lilac_robot.intents import TASK_IDS

EVALUATION_CONDITIONS: tuple[str, ...] = ("nominal", "shifted", "ambiguous")
METHODS: tuple[str, ...] = ("lilac", "lila", "endeff", "nolang", "imitation")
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
        """The scene distribution: `shifted` scenes for that condition, nominal ones otherwise."""
        return "shifted" if self.condition == "shifted" else "nominal"

    @property
    def user_seed(self) -> int:
        """Seed of the user's random choices; independent of the method (paired comparisons)."""
        entropy = [self.seed, TASK_IDS.index(self.task), EVALUATION_CONDITIONS.index(self.condition),
                   USER_GROUP_NAMES.index(self.users)]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def plan_episodes(
    methods: tuple[str, ...], tasks: tuple[str, ...], conditions: tuple[str, ...], users: str, episodes: int, base_seed: int = 0
) -> list[EpisodeSpec]:
    """Every episode of the grid, ordered condition -> method -> task -> index."""
    return [
        EpisodeSpec(method, task, condition, users, index, base_seed + index)
        for condition in conditions
        for method in methods
        for task in tasks
        for index in range(episodes)
    ]
