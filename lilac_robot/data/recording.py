# Exercised by tests/test_record.py, tests/test_teleop_takeover.py
"""Build an `Episode` from a sequence of robot observations (generation, recording, import all agree).

Row t is observation t with the gripper command in force from it; actions are differences of
consecutive rows (`data.actions`), so they describe what the arm did, not what was asked (the
safety filter and the IK may have changed a commanded twist). With `keep_last=False` the final
observation only closes the last row's action and is then dropped: a motion that was still going
on keeps its real last action instead of a zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lilac_robot.data.actions import canonical_quaternions, ee_delta_actions, joint_delta_actions
from lilac_robot.data.episode import Episode, Source, Utterance
from lilac_robot.robot.base import Observation


def episode_from_observations(
    observations: Sequence[Observation],
    gripper_commands: Sequence[float],
    *,
    intent: str,
    source: Source,
    control_rate_hz: float,
    object_names: tuple[str, ...],
    utterances: list[Utterance],
    seed: int | None,
    metadata: dict[str, object],
    keep_last: bool = True,
) -> Episode:
    """The episode of `observations` (one per control step) and the gripper command at each.

    Raises `ValueError` if the two sequences differ in length or fewer than 2 observations are
    given, and `KeyError` if an observation lacks one of `object_names`.
    """
    if len(observations) != len(gripper_commands):
        raise ValueError(f"{len(observations)} observations but {len(gripper_commands)} gripper commands")
    if len(observations) < 2:
        raise ValueError("an episode needs at least 2 observations")
    joint_positions = np.stack([o.joint_positions for o in observations]).astype(float)
    ee_position = np.stack([o.ee_position_base for o in observations]).astype(float)
    ee_quat = canonical_quaternions(np.stack([o.ee_quat_base for o in observations]))
    object_positions = np.stack(
        [np.stack([np.asarray(o.object_positions_base[n], dtype=float) for n in object_names]) for o in observations]
    )
    rows = slice(None) if keep_last else slice(0, len(observations) - 1)
    return Episode(
        intent=intent,
        source=source,
        control_rate_hz=float(control_rate_hz),
        object_names=tuple(object_names),
        utterances=list(utterances),
        joint_positions=joint_positions[rows],
        ee_position=ee_position[rows],
        ee_quat=ee_quat[rows],
        gripper_width=np.array([o.gripper_width for o in observations], dtype=float)[rows],
        gripper_command=np.asarray(gripper_commands, dtype=float)[rows],
        object_positions=object_positions[rows],
        actions_ee_delta=ee_delta_actions(ee_position, ee_quat)[rows],
        actions_joint_delta=joint_delta_actions(joint_positions)[rows],
        seed=seed,
        metadata=dict(metadata),
    )
