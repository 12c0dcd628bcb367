# Exercised by tests/test_teleop_takeover.py
"""Turn the steps of a teleoperated session into a dataset `Episode` (demonstration recording).

Row t of the episode is the observation before step t's command, with that command's gripper
value; the final row is the observation after the last command. Actions are differences of
consecutive rows (`data.actions`), so they describe what the arm did, not what was asked: the
safety filter and the IK may have changed the commanded twist. The typed utterance is attached
with the intent it demonstrates and that intent's alpha label.

Takeovers (HG-DAgger, `control.takeover`): the recorder follows the session's takeover presses, so
it knows at which steps the person drove the arm instead of the model under test (the press steps
themselves command zero and count as neither). `takeover_episode` is the session as an episode
labelled by those steps (`Episode.labels == "intervention"`): training learns only from what the
person did where the model had failed them.
"""

from __future__ import annotations

import numpy as np

from lilac_robot.data.episode import Episode, make_utterance
from lilac_robot.data.recording import episode_from_observations
from lilac_robot.teleop.session import StepInfo
from lilac_robot.world.objects import TRACKED_OBJECTS


class EpisodeRecorder:
    """Collects `StepInfo`s (pass `record` as the session's `on_step`) and builds the episode."""

    def __init__(self) -> None:
        self.steps: list[StepInfo] = []
        self.intervened: list[bool] = []
        self._taking_over = False

    def record(self, info: StepInfo) -> None:
        """Keep one step, and whether the person had taken the arm over at it."""
        if info.user_input.takeover:
            self._taking_over = not self._taking_over
        self.steps.append(info)
        self.intervened.append(self._taking_over and not info.user_input.takeover)

    def episode(
        self, utterance: str, intent: str, control_rate_hz: float, seed: int | None, metadata: dict[str, object] | None = None
    ) -> Episode:
        """The recorded steps as a teleoperation `Episode` (raises ValueError with no steps).

        The simulation reports every tracked object, so `episode_from_observations` never lacks one.
        """
        if not self.steps:
            raise ValueError("no steps were recorded")
        observations = [s.observation for s in self.steps] + [self.steps[-1].next_observation]
        gripper_commands = [s.command.gripper for s in self.steps] + [self.steps[-1].command.gripper]
        episode = episode_from_observations(
            observations,
            gripper_commands,
            intent=intent,
            source="teleop",
            control_rate_hz=control_rate_hz,
            object_names=TRACKED_OBJECTS,
            utterances=[make_utterance(utterance, intent)],
            seed=seed,
            metadata=dict(metadata or {}),
        )
        if any(self.intervened):
            episode.intervention = np.array(self.intervened + [False], dtype=bool)
        return episode

    def takeover_episode(
        self, utterance: str, intent: str, control_rate_hz: float, seed: int | None, metadata: dict[str, object] | None = None
    ) -> Episode | None:
        """The session labelled by its takeovers (module docstring), or None if the person never took over."""
        if not any(self.intervened):
            return None
        return self.episode(utterance, intent, control_rate_hz, seed, {**(metadata or {}), "labels": "intervention"})
