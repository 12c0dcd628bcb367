# Exercised by tests/test_aggregation.py, tests/test_perturb.py
"""Episodes -> the arrays a model trains on: per step a state, an action, a gripper command and the
episode's utterances (each a row of the run's exemplar index).

Every step of an episode is paired, at each epoch, with one utterance drawn uniformly (the
annotators' paraphrases all describe the whole demonstration): by default (`lilac train`,
`utterance_pairing="intent"`) from every utterance in the dataset naming the episode's intent, so
each phrasing's conditioning is trained on all demonstrations of its task, not only on the few it
happened to be annotated on; with "episode", from its own episode's utterances. The utterance
supplies the language embedding and, during training, its alpha *label*.

Steps a generator marked as pushed off the expert's path (`metadata["perturbed_steps"]`, see
`data.generate`) are left out: their actions show the push, not the expert; the recovery that
follows each push is kept. In an episode recorded with takeovers and labelled by them
(`Episode.labels == "intervention"`), only the steps a person had taken over are kept.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from lilac_robot.choices import UTTERANCE_PAIRINGS
from lilac_robot.data.episode import ACTION_DIMS, ActionSpace, Episode
from lilac_robot.errors import UserInputError
from lilac_robot.models.features import episode_states

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Samples:
    """Training arrays: N steps, U distinct utterances, E episodes."""

    states: np.ndarray  # (N, D) raw states
    actions: np.ndarray  # (N, d) raw actions
    gripper: np.ndarray  # (N,) 0 open / 1 closed commanded
    episode_of_step: np.ndarray  # (N,) int, index into `episodes_utterances`
    episodes_utterances: tuple[np.ndarray, ...]  # per episode: rows into `utterances`
    utterances: tuple[str, ...]  # (U,) distinct texts
    intents: tuple[str, ...]  # (U,)
    alphas: np.ndarray  # (U,) alpha labels

    @property
    def num_steps(self) -> int:
        """N."""
        return int(self.states.shape[0])

    def draw_utterances(self, steps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """For each step index, one utterance row of its episode, drawn uniformly."""
        episodes = self.episode_of_step[steps]
        counts = np.array([len(self.episodes_utterances[e]) for e in episodes])
        picks = (rng.random(len(steps)) * counts).astype(int)
        return np.array([self.episodes_utterances[e][p] for e, p in zip(episodes, picks)], dtype=int)

    def utterance_rows(self, steps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """For each step index, an utterance row drawn from its episode's (`draw_utterances`), or
        len(utterances), the no-language row, for a step of an episode without utterances."""
        rows = np.full(len(steps), len(self.utterances), dtype=int)
        has_language = np.array([len(self.episodes_utterances[e]) > 0 for e in self.episode_of_step[steps]], dtype=bool)
        if has_language.any():
            rows[has_language] = self.draw_utterances(steps[has_language], rng)
        return rows

    @property
    def row_alphas(self) -> np.ndarray:
        """(U + 1,) the alpha label of each utterance row, then 1.0 for the no-language row."""
        return np.append(self.alphas, 1.0)


def with_no_language_row(embeddings: np.ndarray) -> np.ndarray:
    """(U + 1, L): the utterance rows' embeddings, then the zero embedding of the no-language row."""
    return np.vstack([embeddings, np.zeros((1, embeddings.shape[1]), dtype=embeddings.dtype)])


def supervised_steps(episode: Episode) -> np.ndarray:
    """(T,) bool: the steps whose actions are supervision. Left out: the steps inside the episode's
    `perturbed_steps` [start, stop) ranges, and in an episode labelled by its interventions
    (`Episode.labels == "intervention"`) every step nobody had taken over."""
    keep = episode.intervened.copy() if episode.labels == "intervention" else np.ones(episode.num_steps, dtype=bool)
    for start, stop in cast(Sequence[Sequence[int]], episode.metadata.get("perturbed_steps", ())):
        keep[int(start) : int(stop)] = False
    return keep


def check_action_space(episodes: Sequence[Episode], action_space: str, where: str) -> None:
    """One sentence unless `action_space` is known and `episodes` carry (non-zero, finite) actions in it."""
    if action_space not in ACTION_DIMS:
        raise UserInputError(f"unknown action space {action_space!r}; choose one of: {', '.join(ACTION_DIMS)}")
    declared = {e.metadata.get("action_space") for e in episodes} - {None}
    if declared and declared != {action_space}:
        raise UserInputError(
            f"{where} holds {', '.join(sorted(map(str, declared)))} actions, not {action_space}; pick the matching --action-space or another dataset"
        )
    total = 0.0
    for index, episode in enumerate(episodes):
        actions = np.asarray(episode.actions(cast(ActionSpace, action_space)), dtype=np.float64)
        if actions.ndim != 2 or actions.shape[1] != ACTION_DIMS[action_space]:
            raise UserInputError(
                f"episode {index} of {where} has {action_space} actions of shape {actions.shape}; expected (T, {ACTION_DIMS[action_space]})"
            )
        if not np.all(np.isfinite(actions)):
            raise UserInputError(f"episode {index} of {where} has NaN or infinite {action_space} actions; fix or regenerate the dataset")
        total += float(np.abs(actions).sum())
    if total == 0.0:
        raise UserInputError(f"{where} has no {action_space} motion (every action is zero); pick the other --action-space")


def kept_episodes(episodes: Sequence[Episode], need_language: bool) -> list[int]:
    """Indices of the episodes `build_samples` uses: all of them, or, when language is needed,
    those with at least one utterance."""
    return [i for i, episode in enumerate(episodes) if not need_language or episode.utterances]


def build_samples(
    episodes: Sequence[Episode],
    action_space: str,
    object_names: Sequence[str],
    need_language: bool,
    where: str = "the dataset",
    *,
    state_features: str,
    utterance_pairing: str = "episode",
) -> Samples:
    """Stack `episodes` into `Samples` (states as `features.episode_states(..., state_features)`);
    episodes without utterances are skipped when language is needed.

    `utterance_pairing` says which utterances a step may be paired with: "episode", the ones its
    episode was annotated with; "intent", every utterance in the dataset naming the intents its
    episode's utterances name (all phrasings of a task describe every demonstration of it).
    """
    if utterance_pairing not in UTTERANCE_PAIRINGS:
        raise ValueError(f"unknown utterance pairing {utterance_pairing!r}; choose one of: {', '.join(UTTERANCE_PAIRINGS)}")
    check_action_space(episodes, action_space, where)
    utterance_rows: dict[str, int] = {}
    intents: list[str] = []
    alphas: list[float] = []
    states, actions, gripper, episode_of_step, per_episode = [], [], [], [], []
    kept = set(kept_episodes(episodes, need_language))
    for index, episode in enumerate(episodes):
        if index not in kept:
            log.warning("skipping a %s episode without utterances", episode.intent)
            continue
        rows = []
        for utterance in episode.utterances:
            if utterance.text not in utterance_rows:
                utterance_rows[utterance.text] = len(intents)
                intents.append(utterance.intent)
                alphas.append(float(utterance.alpha))
            elif intents[utterance_rows[utterance.text]] != utterance.intent:
                log.warning(
                    "utterance %r names both %s and %s; keeping %s",
                    utterance.text,
                    intents[utterance_rows[utterance.text]],
                    utterance.intent,
                    intents[utterance_rows[utterance.text]],
                )
            rows.append(utterance_rows[utterance.text])
        episode_states_array = episode_states(episode, object_names, state_features=state_features)
        if not np.all(np.isfinite(episode_states_array)):
            raise UserInputError(f"a {episode.intent} episode of {where} has NaN or infinite state values; fix or regenerate the dataset")
        keep = supervised_steps(episode)
        per_episode.append(np.array(sorted(set(rows)), dtype=int))
        states.append(episode_states_array[keep])
        actions.append(np.asarray(episode.actions(cast(ActionSpace, action_space)), dtype=np.float64)[keep])
        gripper.append(np.asarray(episode.gripper_command, dtype=float).reshape(-1)[keep])
        episode_of_step.append(np.full(int(keep.sum()), len(per_episode) - 1))
    if utterance_pairing == "intent":
        rows_of_intent: dict[str, list[int]] = {}
        for row, intent in enumerate(intents):
            rows_of_intent.setdefault(intent, []).append(row)
        per_episode = [np.array(sorted({r for row in rows for r in rows_of_intent[intents[row]]}), dtype=int) for rows in per_episode]
    if not states or sum(len(s) for s in states) == 0:
        raise UserInputError(
            f"{where} has no steps to train on{' with utterances' if need_language else ''}; generate or import demonstrations first"
        )
    return Samples(
        states=np.concatenate(states),
        actions=np.concatenate(actions),
        gripper=np.concatenate(gripper),
        episode_of_step=np.concatenate(episode_of_step),
        episodes_utterances=tuple(per_episode),
        utterances=tuple(utterance_rows),
        intents=tuple(intents),
        alphas=np.array(alphas, dtype=float),
    )
