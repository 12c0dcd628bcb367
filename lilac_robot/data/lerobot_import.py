# Exercised by tests/test_lerobot.py
"""`lilac data import-lerobot DIR --out FOLDER`: a LeRobotDataset v3.0 of a Franka as a lilac dataset.

What is read, per episode (frames in `frame_index` order; layout in `data.lerobot_format`):

- joint positions (rad): the `observation.state` columns named joint_1 .. joint_7, or the columns
  `--joint-columns START:STOP` selects;
- the control rate: `fps`;
- the intent: the episode's `lilac/intent` (a lilac export), else `--intent ID` for every episode,
  else `--intent-map FILE.json` ({task string: intent id}), else the task string itself if it is
  an intent id;
- utterances: the `task_aug` rows of `language_persistent` (in order), else the episode's task;
  every `interjection` event that does not repeat one of them is kept in
  `metadata.language_events` as [step, text] (a lilac episode holds one intent, not timed speech);
- intervention flags: `metadata.intervention_steps` ([[start, stop), ...]) when any is set.

Derived when the dataset does not carry them (as `import-lila` does):

- TCP pose: the state's tcp.* columns, else forward kinematics of the joints (`robot.kinematics`);
- gripper width: the state's gripper_width, else nominal (0.08 m open, 0 closed);
- gripper command: the action's gripper_command, else open throughout (`metadata.gripper_command`
  says "not recorded");
- actions: the action's ee_delta.* / joint_delta.* columns, else from consecutive states
  (`data.actions`: the last row is zero);
- object positions: `observation.environment_state` (<object>.x/y/z), else estimated from grasp,
  release and pour points (`data.lila_objects`).

So a lilac export comes back with every array exactly as it was (bitwise with `--dtype float64`,
to float32 rounding with the default float32). Derived arrays differ where the information is
not in the dataset: see docs/dataset-format.md ("LeRobot datasets") for what equal means there.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lilac_robot.data import lerobot_format as fmt
from lilac_robot.data.actions import canonical_quaternions, ee_delta_actions, joint_delta_actions
from lilac_robot.data.episode import Episode, Utterance, make_utterance
from lilac_robot.data.lila import CLOSED_WIDTH_M, OPEN_WIDTH_M
from lilac_robot.data.lila_objects import estimate_objects, fallback_positions, object_trajectories, reference_positions, reject_outliers
from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, TASK_IDS, episode_kind_of
from lilac_robot.robot.kinematics import tcp_pose
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.arm import gripper_closed


@dataclass(frozen=True)
class ImportOptions:
    """How to read a dataset that is not a lilac export (see the module docstring)."""

    intent: str | None = None
    intent_map: Mapping[str, str] | None = None
    joint_columns: tuple[int, int] | None = None


@dataclass
class _RawEpisode:
    index: int
    task: str
    columns: dict[str, np.ndarray]  # feature -> (T, d) or (T,)
    persistent: list  # frame 0's language_persistent rows
    events: list[tuple[int, str]]  # (frame, interjection text)
    lilac: dict[str, Any]


def parse_joint_columns(value: str) -> tuple[int, int]:
    """'START:STOP' -> (start, stop) selecting 7 columns of observation.state."""
    try:
        start, stop = (int(part) for part in value.split(":"))
    except ValueError:
        raise UserInputError(f"--joint-columns {value!r} is not START:STOP; give e.g. 0:7 for the first seven state columns") from None
    if stop - start != 7 or start < 0:
        raise UserInputError(f"--joint-columns {value} selects {stop - start} columns; a Franka has 7 joints (e.g. 0:7)")
    return start, stop


def _read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise UserInputError(f"{path} is missing; {what}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise UserInputError(f"{path} is not valid JSON; the dataset is damaged") from None


def read_info(root: Path) -> dict[str, Any]:
    """meta/info.json, checked to be a v3.0 dataset with a positive whole fps."""
    if not root.is_dir():
        raise UserInputError(f"{root} is not a folder; give the folder of a LeRobot dataset (holding meta/info.json)")
    info = _read_json(root / fmt.INFO_PATH, "a LeRobot dataset has meta/info.json")
    version = str(info.get("codebase_version", ""))
    if version != fmt.CODEBASE_VERSION:
        hint = "convert it with LeRobot's convert_dataset_v21_to_v30 first" if version.startswith("v2") else "only v3.0 is supported"
        raise UserInputError(f"{root} is a LeRobot dataset of codebase_version {version or 'unknown'}; {hint}")
    fps = info.get("fps")
    if not isinstance(fps, (int, float)) or not fps > 0 or not float(fps).is_integer():
        raise UserInputError(f"{root}/{fmt.INFO_PATH} has fps {fps!r}; it must be a positive whole number")
    if not isinstance(info.get("features"), dict) or fmt.STATE_KEY not in info["features"]:
        raise UserInputError(f"{root} has no {fmt.STATE_KEY} feature; lilac needs the arm's joint positions there")
    return info


def _names(info: Mapping[str, Any], key: str) -> list[str] | None:
    feature = info["features"].get(key)
    if feature is None:
        return None
    names = feature.get("names")
    if isinstance(names, dict):  # some datasets nest {"motors": [...]}
        names = next(iter(names.values()), None)
    return [str(n) for n in names] if isinstance(names, list) else None


def _columns(names: list[str] | None, wanted: Sequence[str]) -> list[int] | None:
    if names is None or not set(wanted) <= set(names):
        return None
    return [names.index(name) for name in wanted]


def _read_parquet_files(root: Path, folder: str) -> pa.Table:
    files = sorted((root / folder).glob("chunk-*/file-*.parquet"))
    if not files:
        raise UserInputError(f"{root} has no {folder}/chunk-*/file-*.parquet; the dataset is incomplete")
    try:
        return pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    except (pa.ArrowInvalid, OSError) as error:
        raise UserInputError(f"{root}/{folder} holds a damaged parquet file ({error}); re-download or re-export the dataset") from None


def _matrix(column: pa.ChunkedArray, where: str) -> np.ndarray:
    values = column.to_pylist()
    try:
        return np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    except (TypeError, ValueError):
        raise UserInputError(f"{where} holds missing or ragged values; every frame needs a full vector") from None


def _read_raw(root: Path, info: Mapping[str, Any]) -> list[_RawEpisode]:
    data = _read_parquet_files(root, "data")
    episodes_meta = _read_parquet_files(root, "meta/episodes")
    tasks_table = pq.read_table(root / fmt.TASKS_PATH) if (root / fmt.TASKS_PATH).is_file() else None
    if tasks_table is None or not {"task", "task_index"} <= set(tasks_table.column_names):
        raise UserInputError(f"{root}/{fmt.TASKS_PATH} is missing or has no task and task_index columns")
    tasks = dict(zip(tasks_table.column("task_index").to_pylist(), tasks_table.column("task").to_pylist()))
    for needed in ("episode_index", "frame_index", "task_index", fmt.STATE_KEY):
        if needed not in data.column_names:
            raise UserInputError(f"{root}'s frames have no {needed} column; it is not a LeRobot v3.0 dataset")
    episode_of_frame = np.asarray(data.column("episode_index").to_pylist())
    frame_index = np.asarray(data.column("frame_index").to_pylist())
    meta_rows = {row["episode_index"]: row for row in episodes_meta.to_pylist()}
    numeric = [key for key in (fmt.STATE_KEY, fmt.ENVIRONMENT_KEY, fmt.ACTION_KEY) if key in data.column_names]
    matrices = {key: _matrix(data.column(key), f"{root} {key}") for key in numeric}
    intervention = (
        np.asarray(data.column(fmt.INTERVENTION_KEY).to_pylist(), dtype=bool) if fmt.INTERVENTION_KEY in data.column_names else None
    )
    persistent = data.column(fmt.LANGUAGE_PERSISTENT).to_pylist() if fmt.LANGUAGE_PERSISTENT in data.column_names else None
    events = data.column(fmt.LANGUAGE_EVENTS).to_pylist() if fmt.LANGUAGE_EVENTS in data.column_names else None
    task_of_frame = np.asarray(data.column("task_index").to_pylist())
    raw = []
    for episode in sorted(set(episode_of_frame.tolist())):
        rows = np.flatnonzero(episode_of_frame == episode)
        rows = rows[np.argsort(frame_index[rows], kind="stable")]
        if not np.array_equal(frame_index[rows], np.arange(len(rows))):
            raise UserInputError(f"episode {episode} of {root} has frame indices that are not 0..{len(rows) - 1}; the dataset is damaged")
        if len(rows) < 2:
            raise UserInputError(f"episode {episode} of {root} has {len(rows)} frame; an episode needs at least 2")
        task_index = int(task_of_frame[rows[0]])
        if task_index not in tasks:
            raise UserInputError(f"episode {episode} of {root} uses task_index {task_index}, which {fmt.TASKS_PATH} does not list")
        columns = {key: value[rows] for key, value in matrices.items()}
        if intervention is not None:
            columns[fmt.INTERVENTION_KEY] = intervention[rows]
        said = [
            (int(t), str(row["content"]))
            for t, frame in enumerate(rows)
            for row in ((events[frame] or []) if events else [])
            if row.get("style") == fmt.INTERJECTION_STYLE and row.get("content")
        ]
        meta = meta_rows.get(episode, {})
        raw.append(
            _RawEpisode(
                int(episode),
                str(tasks[task_index]),
                columns,
                (persistent[rows[0]] or []) if persistent else [],
                said,
                {k: v for k, v in meta.items() if k.startswith("lilac/")},
            )
        )
    return raw


def _intent(raw: _RawEpisode, options: ImportOptions, root: Path) -> str:
    intent = (
        raw.lilac.get("lilac/intent")
        or options.intent
        or (options.intent_map or {}).get(raw.task)
        or (raw.task if raw.task in INTENT_IDS else None)
    )
    if intent is None:
        raise UserInputError(
            f"episode {raw.index} of {root} has the task {raw.task!r}, which names no lilac intent; "
            f"pass --intent ID or --intent-map FILE.json mapping task strings to intent ids"
        )
    if intent not in INTENT_IDS:
        raise UserInputError(f"episode {raw.index} of {root} maps to unknown intent {intent!r}; valid ids are: {', '.join(INTENT_IDS)}")
    return str(intent)


def _utterances(raw: _RawEpisode, intent: str) -> list[Utterance]:
    texts = [str(r["content"]) for r in raw.persistent if r.get("style") == fmt.TASK_AUG_STYLE and r.get("content")]
    if "lilac/utterance_intents" in raw.lilac:
        intents = list(raw.lilac["lilac/utterance_intents"] or [])
        if len(intents) != len(texts):
            raise UserInputError(
                f"episode {raw.index} lists {len(intents)} utterance intents for {len(texts)} task_aug rows; the export is damaged"
            )
        return [make_utterance(text, utterance_intent) for text, utterance_intent in zip(texts, intents, strict=True)]
    return [make_utterance(text, intent) for text in (texts or [raw.task])]


@dataclass(frozen=True)
class _Arm:
    """One episode's arm signals, read or derived (see the module docstring), before objects and language."""

    raw: _RawEpisode
    intent: str
    q: np.ndarray  # (T, 7) rad
    position: np.ndarray  # (T, 3) m
    quat: np.ndarray  # (T, 4) (w, x, y, z)
    command: np.ndarray  # (T,) 0 open / 1 closed
    width: np.ndarray  # (T,) m
    action: np.ndarray | None  # (T, d) the dataset's action rows, if any


def _flag_ranges(flags: np.ndarray) -> list[list[int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _convert(raws: Sequence[_RawEpisode], info: Mapping[str, Any], options: ImportOptions, root: Path) -> list[Episode]:
    state_names = _names(info, fmt.STATE_KEY)
    action_names = _names(info, fmt.ACTION_KEY)
    joint_index = list(range(*options.joint_columns)) if options.joint_columns else _columns(state_names, fmt.JOINT_NAMES)
    if joint_index is None:
        raise UserInputError(
            f"{root}'s {fmt.STATE_KEY} has no columns named joint_1..joint_7; pass --joint-columns START:STOP for the 7 joint positions (rad)"
        )
    tcp_index = _columns(state_names, fmt.TCP_NAMES)
    width_index = _columns(state_names, (fmt.GRIPPER_WIDTH_NAME,))
    command_index = _columns(action_names, (fmt.GRIPPER_COMMAND_NAME,))
    ee_index, joint_delta_index = _columns(action_names, fmt.EE_DELTA_NAMES), _columns(action_names, fmt.JOINT_DELTA_NAMES)
    environment_index = _columns(_names(info, fmt.ENVIRONMENT_KEY), fmt.environment_names(TRACKED_OBJECTS))
    fps = float(info["fps"])
    prepared = []
    for raw in raws:
        intent = _intent(raw, options, root)
        state = raw.columns[fmt.STATE_KEY]
        if state.shape[1] < max(joint_index) + 1:
            raise UserInputError(
                f"episode {raw.index} of {root} has {state.shape[1]} state columns; the joint columns need {max(joint_index) + 1}"
            )
        q = state[:, joint_index]
        if tcp_index is not None:
            position, quat = state[:, tcp_index[:3]], state[:, tcp_index[3:]]
        else:
            position, quat = tcp_pose(q)
            quat = canonical_quaternions(quat)
        action = raw.columns.get(fmt.ACTION_KEY)
        command = action[:, command_index[0]] if command_index is not None and action is not None else np.zeros(len(q))
        width = state[:, width_index[0]] if width_index is not None else np.where(gripper_closed(command), CLOSED_WIDTH_M, OPEN_WIDTH_M)
        prepared.append(_Arm(raw, intent, q, position, quat, command, width, action))
    # Objects are estimated per task from every episode of it, as import-lila does (medians over the import).
    estimates = {
        i: estimate_objects(arm.intent, arm.position, arm.quat, gripper_closed(arm.command))
        for i, arm in enumerate(prepared)
        if environment_index is None and arm.intent in TASK_IDS
    }
    references = reference_positions([prepared[i].intent for i in estimates], list(estimates.values())) if estimates else {}
    episodes = []
    for i, arm in enumerate(prepared):
        raw, intent, q, position = arm.raw, arm.intent, arm.q, arm.position
        metadata: dict[str, Any] = (
            json.loads(raw.lilac["lilac/metadata"])
            if raw.lilac.get("lilac/metadata")
            else {
                "kind": episode_kind_of(intent),
                "lerobot_episode_index": raw.index,
                "lerobot_task": raw.task,
            }
        )
        if environment_index is not None:
            objects = raw.columns[fmt.ENVIRONMENT_KEY][:, environment_index].reshape(len(q), len(TRACKED_OBJECTS), 3)
        else:
            estimate = reject_outliers(intent, estimates[i], references) if i in estimates else None
            fallback = (
                fallback_positions(intent, references, TRACKED_OBJECTS)
                if references
                else {n: (np.zeros(3), "unknown") for n in TRACKED_OBJECTS}
            )
            if estimate is not None:
                objects, methods = object_trajectories(intent, estimate, position, fallback, TRACKED_OBJECTS)
            else:
                objects = np.repeat(np.stack([fallback[n][0] for n in TRACKED_OBJECTS])[None], len(q), axis=0)
                methods = {n: fallback[n][1] for n in TRACKED_OBJECTS}
            metadata.setdefault("object_position_methods", methods)
        if command_index is None:
            metadata.setdefault("gripper_command", "not recorded (stored as open)")
        utterances = _utterances(raw, intent)
        spoken = {u.text for u in utterances}
        extra_events = [[step, text] for step, text in raw.events if text not in spoken]
        if extra_events:
            metadata["language_events"] = extra_events
        flags = raw.columns.get(fmt.INTERVENTION_KEY)
        if flags is not None and flags.any():
            metadata["intervention_steps"] = _flag_ranges(flags)
        seed = raw.lilac.get("lilac/seed")
        episode = Episode(
            intent=intent,
            source=raw.lilac.get("lilac/source") or "lerobot-import",
            control_rate_hz=fps,
            object_names=TRACKED_OBJECTS,
            utterances=utterances,
            joint_positions=q,
            ee_position=position,
            ee_quat=arm.quat,
            gripper_width=arm.width,
            gripper_command=arm.command,
            object_positions=objects,
            actions_ee_delta=arm.action[:, ee_index]
            if ee_index is not None and arm.action is not None
            else ee_delta_actions(position, arm.quat),
            actions_joint_delta=arm.action[:, joint_delta_index]
            if joint_delta_index is not None and arm.action is not None
            else joint_delta_actions(q),
            seed=None if seed is None or (isinstance(seed, float) and math.isnan(seed)) else int(seed),
            metadata=metadata,
        )
        episode.validate(where=f"episode {raw.index} of {root}")
        episodes.append(episode)
    return episodes


def read_lerobot(root: Path, options: ImportOptions = ImportOptions()) -> tuple[list[Episode], dict[str, Any]]:
    """(lilac episodes, the lilac manifest it was exported from or {}) of the LeRobot dataset at `root`."""
    root = Path(root)
    info = read_info(root)
    raws = _read_raw(root, info)
    if len(raws) != int(info.get("total_episodes", len(raws))):
        raise UserInputError(
            f"{root} declares {info.get('total_episodes')} episodes but its data holds {len(raws)}; the dataset is incomplete"
        )
    manifest = _read_json(root / fmt.LILAC_MANIFEST_PATH, "") if (root / fmt.LILAC_MANIFEST_PATH).is_file() else {}
    return _convert(raws, info, options, root), manifest
