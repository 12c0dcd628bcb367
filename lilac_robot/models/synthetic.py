# Exercised by tests/test_models_properties.py, tests/test_console_browser.py
"""Synthetic demonstrations with a known latent structure, for tests and as a benchmark fallback.

Not a simulation: no physics, no inverse kinematics. Each episode moves the tool in a straight line
at a constant speed from a random start (base frame, metres):
* an instruction moves towards its task's object (`GOAL_OBJECT`, placed at random per episode), turning
  about z at a task-specific rate: the direction depends on the state (alpha = 1);
* a pure correction moves along its fixed user-frame direction (`intents.correction_twist_base`)
  from varied starts: the direction does not depend on the state (alpha = 0);
* "lower-bowl" moves down, "tilt-cup" rolls the tool about x.
Joint positions follow the tool through a fixed linear map (q = q_home + M p), so joint-delta
actions exist too. Actions are differenced exactly as the dataset code does (`data.actions`), and
utterances are drawn from the packaged training phrasings. This is what "training lowers held-out
error" and the model's properties are checked on until generated data exists.
"""

from __future__ import annotations

import numpy as np

from lilac_robot.data.actions import ee_delta_actions, joint_delta_actions
from lilac_robot.data.annotations import load_phrasings, sample_utterances
from lilac_robot.data.episode import Episode
from lilac_robot.intents import CORRECTION_IDS, IN_BETWEEN_IDS, TASK_IDS, correction_twist_base
from lilac_robot.world import rotations as rotation_maths
from lilac_robot.world.arm import HOME_JOINT_POSITIONS
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.rotations import Rotation
from lilac_robot.world.tasks import TASK_SPECS

CONTROL_RATE_HZ = 10.0
SPEED_M_PER_STEP = 0.01
# An instruction heads for its task's carried object; pour-coffee for its mug instead, so that the
# two pour instructions differ in direction and not only in turn rate.
GOAL_OBJECT = {task: TASK_SPECS[task].carried for task in TASK_IDS} | {"pour-coffee": TASK_SPECS["pour-coffee"].target}
_Q_HOME = np.round(HOME_JOINT_POSITIONS, 3)  # the ready pose to the millimetre-radian (as the data were first made)
_Q_FROM_P = np.random.default_rng(1234).normal(scale=0.5, size=(7, 3))


def _episode(intent: str, rng: np.random.Generator, steps: int, phrasings: dict[str, list[str]]) -> Episode:
    start = rng.uniform([0.3, -0.3, 0.2], [0.6, 0.3, 0.5])
    objects = rng.uniform([0.3, -0.4, 0.0], [0.7, 0.4, 0.1], size=(len(TRACKED_OBJECTS), 3))
    linear, angular = np.zeros(3), np.zeros(3)
    if intent in TASK_IDS:
        target = objects[TRACKED_OBJECTS.index(GOAL_OBJECT[intent])] + np.array([0.0, 0.0, 0.1])
        linear = (target - start) / max(np.linalg.norm(target - start), 1e-9) * SPEED_M_PER_STEP
        angular = np.array([0.0, 0.0, 0.02 * (TASK_IDS.index(intent) - 2)])
    elif intent in CORRECTION_IDS:
        twist = correction_twist_base(intent)
        linear, angular = twist[:3] * SPEED_M_PER_STEP, twist[3:] * 0.05
    elif intent == IN_BETWEEN_IDS[0]:
        linear = np.array([0.0, 0.0, -SPEED_M_PER_STEP])
    else:
        angular = np.array([0.05, 0.0, 0.0])
    t = np.arange(steps)[:, None]
    positions = start + t * linear
    quats = rotation_maths.wxyz(Rotation.from_rotvec(t * angular) * Rotation.from_euler("x", np.pi))
    joints = _Q_HOME + (positions - start) @ _Q_FROM_P.T
    return Episode(
        intent=intent,
        source="expert",
        control_rate_hz=CONTROL_RATE_HZ,
        object_names=TRACKED_OBJECTS,
        utterances=sample_utterances(phrasings, intent, 4, rng),
        joint_positions=joints,
        ee_position=positions,
        ee_quat=quats,
        gripper_width=np.full(steps, 0.08),
        gripper_command=(t[:, 0] > steps * 0.8).astype(float),
        object_positions=np.repeat(objects[None], steps, axis=0),
        actions_ee_delta=ee_delta_actions(positions, quats),
        actions_joint_delta=joint_delta_actions(joints),
    )


def synthetic_episodes(seed: int = 0, per_task: int = 10, per_correction: int = 3, steps: int = 40) -> list[Episode]:
    """`per_task` episodes of each task and `per_correction` of each correction and in-between intent."""
    rng = np.random.default_rng(seed)
    phrasings = load_phrasings()
    episodes = [_episode(task, rng, steps, phrasings) for task in TASK_IDS for _ in range(per_task)]
    episodes += [_episode(intent, rng, steps, phrasings) for intent in CORRECTION_IDS + IN_BETWEEN_IDS for _ in range(per_correction)]
    return episodes
