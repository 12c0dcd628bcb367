# Exercised by tests/test_faults_files.py, tests/test_lila_import.py
"""Import the public LILA dataset (Karamcheti et al., CoRL 2021) as this project's episodes.

The release has two folders (splits), each with `<task>.pkl` and `<task>.jsonl` per task:

    lila-demonstrations-mturk/   15 demonstrations per task (latent-action training)  -> split "lila"
    il-demonstrations-mturk/     30 demonstrations per task (imitation learning)      -> split "il"

A `.pkl` holds a list of demonstrations; each is a list of 21-D float arrays recorded every 0.1 s
(7 joint positions rad, 7 joint velocities rad/s, 7 joint torques N m) with the string "<GRIP>"
between two steps wherever the gripper toggled. A `.jsonl` line `{"id": i, "language": [...]}`
holds the crowd-sourced instructions of demonstration i. Pickles are read with the restricted
unpickler (`safe_pickle`), so a tampered file cannot run code, and what they hold is checked
element by element before any array is built: at most `MAX_DEMOS_PER_FILE` demonstrations of at
most `MAX_STEPS_PER_DEMO` steps, each step a `GRIP_MARKER` or 21 real numbers.

Conversion to an `Episode` (base frame of LILA's Panda, SI units):
- joint positions = the first 7 numbers; joint-delta actions q_{t+1} - q_t at the recorded 10 Hz;
- gripper command: open at the start, toggled at each "<GRIP>" (markers before step t apply from
  step t on; two markers at one step cancel); gripper width is not recorded, so it is the nominal
  `OPEN_WIDTH_M` when open and `CLOSED_WIDTH_M` when closed;
- TCP pose by the project's forward kinematics (`robot.kinematics.tcp_pose`), ee-delta actions
  from consecutive poses (`data.actions`);
- object positions estimated from grasp, release and pour points (`data.lila_objects`), then
  moved into the frame of the simulated twin of the demonstration's workspace
  (`data.lila_twin.in_twin_frame`: where the twin's objects are, as the simulation reports them);
- every crowd-sourced sentence becomes an utterance with intent = the task id (alpha 1).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import Final, cast

import numpy as np

from lilac_robot.data.actions import canonical_quaternions, ee_delta_actions, joint_delta_actions
from lilac_robot.data.episode import Episode, make_utterance
from lilac_robot.data.lila_objects import estimated_object_positions
from lilac_robot.data.lila_twin import in_twin_frame
from lilac_robot.data.safe_pickle import load_restricted_pickle
from lilac_robot.errors import UserInputError
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.base import ARM_DOF
from lilac_robot.robot.kinematics import tcp_pose
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.scene import World

SPLIT_FOLDERS: Final[dict[str, str]] = {"lila": "lila-demonstrations-mturk", "il": "il-demonstrations-mturk"}
GRIP_MARKER: Final[str] = "<GRIP>"
STATE_DIM: Final[int] = 21
RECORDED_RATE_HZ: Final[float] = 10.0
OPEN_WIDTH_M: Final[float] = 0.08
CLOSED_WIDTH_M: Final[float] = 0.0
MAX_DEMOS_PER_FILE: Final[int] = 10_000
MAX_STEPS_PER_DEMO: Final[int] = 100_000
MAX_LANGUAGE_FILE_BYTES: Final[int] = 64 * 2**20
MAX_STATE_MAGNITUDE: Final[float] = 1e6  # rad, rad/s, N m: anything larger is not a recorded state


@dataclass(frozen=True)
class LilaDemo:
    """One raw LILA demonstration: states (T, 21), the gripper state per step, and its sentences."""

    split: str
    task: str
    demo_id: int
    states: np.ndarray  # (T, 21): q (rad), dq (rad/s), tau (N m)
    gripper_closed: np.ndarray  # (T,) bool
    grip_marker_steps: tuple[int, ...]  # step index each "<GRIP>" preceded
    sentences: tuple[str, ...]
    source_file: str


def _parse_demo(raw: object, where: str) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """States, gripper state and marker steps of one pickled demonstration."""
    if not isinstance(raw, list):
        raise UserInputError(f"{where} is a {type(raw).__name__}, not a list of states; the file is not a LILA demonstration pickle")
    if len(raw) > MAX_STEPS_PER_DEMO:
        raise UserInputError(f"{where} has {len(raw)} entries, more than the {MAX_STEPS_PER_DEMO} a LILA demonstration may have")
    states: list[np.ndarray] = []
    markers: list[int] = []
    for item in raw:
        if isinstance(item, str):
            if item != GRIP_MARKER:
                raise UserInputError(f"{where} contains the unexpected string {item[:40]!r}; only {GRIP_MARKER!r} markers may appear")
            markers.append(len(states))
            continue
        state = _state(item)
        if state is None:
            raise UserInputError(
                f"{where} step {len(states)} is {_describe(item)}, not {STATE_DIM} finite real numbers of magnitude below "
                f"{MAX_STATE_MAGNITUDE:g}; the file is not a LILA demonstration pickle"
            )
        states.append(state)
    if len(states) < 2:
        raise UserInputError(f"{where} has {len(states)} states; a demonstration needs at least 2")
    toggles = np.zeros(len(states) + 1, dtype=int)
    np.add.at(toggles, markers, 1)
    gripper_closed = (np.cumsum(toggles)[: len(states)] % 2).astype(bool)
    return np.stack(states), gripper_closed, tuple(markers)


def _state(item: object) -> np.ndarray | None:
    """One state as a (21,) float array, or None unless it is 21 finite real numbers below `MAX_STATE_MAGNITUDE`
    (a plain-number array, or a list/tuple of numbers; checked before anything is converted)."""
    if isinstance(item, np.ndarray):
        if item.shape != (STATE_DIM,) or item.dtype.kind not in "fiu":
            return None
    elif not (
        isinstance(item, list | tuple)
        and len(item) == STATE_DIM
        and all(
            isinstance(x, Real) and not isinstance(x, bool) and -MAX_STATE_MAGNITUDE < cast(float, x) < MAX_STATE_MAGNITUDE for x in item
        )
    ):
        return None
    state = np.asarray(item, dtype=float)
    return state if np.all(np.isfinite(state)) and np.all(np.abs(state) < MAX_STATE_MAGNITUDE) else None


def _describe(item: object) -> str:
    if isinstance(item, np.ndarray):
        return f"an array of shape {item.shape} and dtype {item.dtype}"
    if isinstance(item, list | tuple):
        return f"a {type(item).__name__} of {len(item)} items"
    return f"a {type(item).__name__}"


def _read_sentences(path: Path, count: int) -> list[tuple[str, ...]]:
    """The sentence lists of `count` demonstrations from a `.jsonl` file, in demonstration order."""
    try:
        if path.stat().st_size > MAX_LANGUAGE_FILE_BYTES:
            raise ValueError(path)
        lines = [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
        records = [json.loads(line) for line in lines]
        if not all(
            isinstance(r, dict) and isinstance(r["language"], list) and all(isinstance(t, str) for t in r["language"]) for r in records
        ):
            raise TypeError(path)
        by_id = {int(r["id"]): tuple(r["language"]) for r in records}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError, OverflowError, RecursionError):
        raise UserInputError(f'{path} is not a LILA language file (one {{"id": i, "language": [...]}} object per line)') from None
    if sorted(by_id) != list(range(count)):
        raise UserInputError(
            f"{path} has sentences for {len(by_id)} demonstration ids, but its pickle holds {count} demonstrations (ids 0..{count - 1})"
        )
    return [by_id[i] for i in range(count)]


def read_lila_split(lila_dir: Path, split: str, task: str) -> list[LilaDemo]:
    """The raw demonstrations of one task in one split, validated."""
    folder = Path(lila_dir) / SPLIT_FOLDERS[split]
    pickle_path, language_path = folder / f"{task}.pkl", folder / f"{task}.jsonl"
    for path in (pickle_path, language_path):
        if not path.is_file():
            raise UserInputError(f"{path} is missing; {lila_dir} must be the LILA release folder with {', '.join(SPLIT_FOLDERS.values())}")
    raw = load_restricted_pickle(pickle_path)
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_DEMOS_PER_FILE:
        raise UserInputError(f"{pickle_path} does not hold a list of 1 to {MAX_DEMOS_PER_FILE} demonstrations")
    sentences = _read_sentences(language_path, len(raw))
    demos = []
    for demo_id, (raw_demo, demo_sentences) in enumerate(zip(raw, sentences, strict=True)):
        states, gripper_closed, markers = _parse_demo(raw_demo, f"{pickle_path} demonstration {demo_id}")
        demos.append(LilaDemo(split, task, demo_id, states, gripper_closed, markers, demo_sentences, f"{SPLIT_FOLDERS[split]}/{task}.pkl"))
    return demos


def read_lila(lila_dir: Path, tasks: Sequence[str] = TASK_IDS, splits: Sequence[str] = tuple(SPLIT_FOLDERS)) -> list[LilaDemo]:
    """Every raw demonstration of `tasks` in `splits` (default both), in `SPLIT_FOLDERS` order."""
    lila_dir = Path(lila_dir)
    if not lila_dir.is_dir():
        raise UserInputError(
            f"{lila_dir} is not a folder; give the folder of the LILA release (holding {', '.join(SPLIT_FOLDERS.values())})"
        )
    missing = [name for name in SPLIT_FOLDERS.values() if not (lila_dir / name).is_dir()]
    if missing:
        raise UserInputError(
            f"{lila_dir} has no {missing[0]}/ folder; give the folder of the LILA release (holding {', '.join(SPLIT_FOLDERS.values())})"
        )
    unknown = [t for t in tasks if t not in TASK_IDS]
    if unknown:
        raise UserInputError(f"unknown task id {unknown[0]!r}; choose any of: {', '.join(TASK_IDS)}")
    unknown = [s for s in splits if s not in SPLIT_FOLDERS]
    if unknown or not splits:
        raise UserInputError(f"unknown split {(unknown or [''])[0]!r}; choose any of: {', '.join(SPLIT_FOLDERS)}")
    return [demo for split in SPLIT_FOLDERS if split in splits for task in tasks for demo in read_lila_split(lila_dir, split, task)]


def _marker_quality(demo: LilaDemo, detected_grasp: int | None, accepted_grasp: int | None) -> str:
    """'none' (no "<GRIP>" recorded: the gripper command is unknown and stored as open), 'suspect'
    (the first closing is far from where the task's other demonstrations grasp: a marker is
    missing, so the gripper command is likely inverted), or 'consistent'."""
    if not demo.grip_marker_steps:
        return "none"
    return "suspect" if detected_grasp is not None and accepted_grasp is None else "consistent"


def convert_lila(demos: Sequence[LilaDemo], object_names: tuple[str, ...] = TRACKED_OBJECTS) -> list[Episode]:
    """Episodes for raw demonstrations (objects missing from a demonstration take the import median),
    objects in the twin's frame."""
    poses = [tcp_pose(demo.states[:, :ARM_DOF]) for demo in demos]
    estimates = estimated_object_positions(
        [demo.task for demo in demos], [p for p, _ in poses], [q for _, q in poses], [demo.gripper_closed for demo in demos], object_names
    )
    episodes = []
    for demo, (position, quat), (object_positions, methods, raw_estimate, estimate) in zip(demos, poses, estimates, strict=True):
        quat = canonical_quaternions(quat)
        joint_positions = demo.states[:, :ARM_DOF]
        gripper_command = demo.gripper_closed.astype(float)
        episode = Episode(
            intent=demo.task,
            source="lila-import",
            control_rate_hz=RECORDED_RATE_HZ,
            object_names=object_names,
            utterances=[make_utterance(text, demo.task) for text in demo.sentences],
            joint_positions=joint_positions,
            ee_position=position,
            ee_quat=quat,
            gripper_width=np.where(demo.gripper_closed, CLOSED_WIDTH_M, OPEN_WIDTH_M),
            gripper_command=gripper_command,
            object_positions=object_positions,
            actions_ee_delta=ee_delta_actions(position, quat),
            actions_joint_delta=joint_delta_actions(joint_positions),
            seed=None,
            metadata={
                "kind": "task",
                "split": demo.split,
                "lila_demo_id": demo.demo_id,
                "lila_file": demo.source_file,
                "grip_marker_steps": list(demo.grip_marker_steps),
                "gripper_width": "nominal (LILA does not record it)",
                "object_position_methods": methods,
                "gripper_markers": _marker_quality(demo, raw_estimate.grasp_step, estimate.grasp_step),
            },
        )
        episode.validate(where=f"{demo.source_file} demonstration {demo.demo_id}")
        episodes.append(episode)
    world = World()
    return [in_twin_frame(episode, world) for episode in episodes]
