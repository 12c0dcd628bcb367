"""Turn the steps of a teleoperated session into a dataset `Episode` (demonstration recording).

Row t of the episode is the observation before step t's command, with that command's gripper
value; the final row is the observation after the last command. Actions are differences of
consecutive rows (`data.actions`), so they describe what the arm did, not what was asked: the
safety filter and the IK may have changed the commanded twist. The typed utterance is attached
with the intent it demonstrates and that intent's alpha label.
"""

from __future__ import annotations

import numpy as np

from lilac_robot.data.actions import ee_delta_actions, joint_delta_actions
from lilac_robot.data.episode import Episode, make_utterance
from lilac_robot.teleop.session import StepInfo
from lilac_robot.world.objects import TRACKED_OBJECTS


class EpisodeRecorder:
    """Collects `StepInfo`s (pass `record` as the session's `on_step`) and builds the episode."""

    def __init__(self) -> None:
        self.steps: list[StepInfo] = []

    def record(self, info: StepInfo) -> None:
        """Keep one step."""
        self.steps.append(info)

    def episode(self, utterance: str, intent: str, control_rate_hz: float, seed: int | None, metadata: dict[str, object] | None = None) -> Episode:
        """The recorded steps as a teleoperation `Episode` (raises ValueError with no steps)."""
        if not self.steps:
            raise ValueError("no steps were recorded")
        observations = [s.observation for s in self.steps] + [self.steps[-1].next_observation]
        gripper_command = np.array([s.command.gripper for s in self.steps] + [self.steps[-1].command.gripper], dtype=float)
        joint_positions = np.stack([o.joint_positions for o in observations])
        ee_position = np.stack([o.ee_position_base for o in observations])
        ee_quat = np.stack([o.ee_quat_base for o in observations])
        object_positions = np.stack(
            [np.stack([np.asarray(o.object_positions_base.get(name, np.full(3, np.nan))) for name in TRACKED_OBJECTS]) for o in observations]
        )
        return Episode(
            intent=intent,
            source="teleop",
            control_rate_hz=control_rate_hz,
            object_names=TRACKED_OBJECTS,
            utterances=[make_utterance(utterance, intent)],
            joint_positions=joint_positions,
            ee_position=ee_position,
            ee_quat=ee_quat,
            gripper_width=np.array([o.gripper_width for o in observations], dtype=float),
            gripper_command=gripper_command,
            object_positions=object_positions,
            actions_ee_delta=ee_delta_actions(ee_position, ee_quat),
            actions_joint_delta=joint_delta_actions(joint_positions),
            seed=seed,
            metadata=dict(metadata or {}),
        )
