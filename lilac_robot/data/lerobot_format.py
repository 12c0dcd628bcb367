# Exercised by tests/test_lerobot.py
"""The LeRobotDataset v3.0 layout as lilac-robot writes and reads it (`lerobot_export`, `lerobot_import`).

    DIR/
      meta/info.json                          codebase_version "v3.0", fps, features, counts, path templates
      meta/stats.json                         per feature: min, max, mean, std, count, q01, q10, q50, q90, q99
      meta/tasks.parquet                      task (string, the pandas index), task_index (int64)
      meta/lilac_dataset.json                 the exported lilac dataset's manifest (LeRobot ignores it)
      meta/episodes/chunk-000/file-000.parquet   one row per episode: episode_index, tasks, length,
                                              data/..., dataset_from_index, dataset_to_index,
                                              videos/<key>/..., meta/episodes/..., stats/<feature>/<stat>,
                                              and lilac/... (what a lilac episode needs beyond LeRobot's fields)
      data/chunk-000/file-000.parquet         one row per frame (FRAME_FEATURES)
      videos/observation.images.<camera>/chunk-000/file-000.mp4   with --video; every episode, one after another

Frames (one per control step t of an episode, timestamp = t / fps):

    observation.state               (15,)  joint_1..joint_7 (rad), gripper_width (m), tcp.x/y/z (m),
                                           tcp.qw/qx/qy/qz (unit quaternion), base frame
    observation.environment_state   (3N,)  <object>.x/y/z of every tracked object (m, base frame)
    action                          (14,)  ee_delta.x/y/z (m), ee_delta.rx/ry/rz (rotation vector, rad),
                                           joint_delta.joint_1..joint_7 (rad), gripper_command (0 open, 1 closed):
                                           both action spaces of `data.episode`, over the next control period
    intervention                    bool   the step was a person's takeover (all false until takeovers are recorded)
    language_persistent             rows   one `task_aug` row (role user, timestamp 0) per utterance of the
                                           episode, on every frame: the episode's phrasings, in order
    language_events                 rows   on frame 0 of a correction (or in-between) episode, one
                                           `interjection` row (role user): the correction, said at that step
    timestamp, frame_index, episode_index, index, task_index   LeRobot's bookkeeping; task = the first utterance

The language columns follow LeRobot's steerable-annotation schema (rows of role, content, style,
camera, tool_calls; persistent rows also carry a timestamp). Floats are float32 by default
(what LeRobot policies consume) or float64 (`--dtype float64`, every number kept exactly).
"""

from __future__ import annotations

from typing import Final

import pyarrow as pa

CODEBASE_VERSION: Final[str] = "v3.0"
ROBOT_TYPE: Final[str] = "franka"
CHUNK_FILE: Final[str] = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH: Final[str] = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH: Final[str] = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
EPISODES_PATH: Final[str] = "meta/episodes/" + CHUNK_FILE + ".parquet"
INFO_PATH: Final[str] = "meta/info.json"
STATS_PATH: Final[str] = "meta/stats.json"
TASKS_PATH: Final[str] = "meta/tasks.parquet"
LILAC_MANIFEST_PATH: Final[str] = "meta/lilac_dataset.json"
CHUNKS_SIZE: Final[int] = 1000
DATA_FILES_SIZE_IN_MB: Final[int] = 100
VIDEO_FILES_SIZE_IN_MB: Final[int] = 200
QUANTILES: Final[tuple[float, ...]] = (0.01, 0.10, 0.50, 0.90, 0.99)
DTYPES: Final[tuple[str, ...]] = ("float32", "float64")

STATE_KEY: Final[str] = "observation.state"
ENVIRONMENT_KEY: Final[str] = "observation.environment_state"
ACTION_KEY: Final[str] = "action"
INTERVENTION_KEY: Final[str] = "intervention"
LANGUAGE_PERSISTENT: Final[str] = "language_persistent"
LANGUAGE_EVENTS: Final[str] = "language_events"
IMAGE_KEY_PREFIX: Final[str] = "observation.images."
INTERJECTION_STYLE: Final[str] = "interjection"
TASK_AUG_STYLE: Final[str] = "task_aug"

JOINT_NAMES: Final[tuple[str, ...]] = tuple(f"joint_{i}" for i in range(1, 8))
TCP_NAMES: Final[tuple[str, ...]] = ("tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz")
GRIPPER_WIDTH_NAME: Final[str] = "gripper_width"
STATE_NAMES: Final[tuple[str, ...]] = JOINT_NAMES + (GRIPPER_WIDTH_NAME,) + TCP_NAMES
EE_DELTA_NAMES: Final[tuple[str, ...]] = tuple(f"ee_delta.{axis}" for axis in ("x", "y", "z", "rx", "ry", "rz"))
JOINT_DELTA_NAMES: Final[tuple[str, ...]] = tuple(f"joint_delta.{name}" for name in JOINT_NAMES)
GRIPPER_COMMAND_NAME: Final[str] = "gripper_command"
ACTION_NAMES: Final[tuple[str, ...]] = EE_DELTA_NAMES + JOINT_DELTA_NAMES + (GRIPPER_COMMAND_NAME,)

# Per-episode columns of meta/episodes beyond LeRobot's own: what makes the import of a lilac export lossless.
LILAC_COLUMNS: Final[dict[str, pa.DataType]] = {
    "lilac/intent": pa.string(),
    "lilac/utterance_intents": pa.list_(pa.string()),
    "lilac/source": pa.string(),
    "lilac/seed": pa.int64(),
    "lilac/metadata": pa.string(),  # JSON object
}


def environment_names(object_names: tuple[str, ...]) -> tuple[str, ...]:
    """`observation.environment_state` column names for the tracked objects, in order."""
    return tuple(f"{name}.{axis}" for name in object_names for axis in ("x", "y", "z"))


def _json_type() -> pa.DataType:
    return pa.json_() if hasattr(pa, "json_") else pa.string()


def persistent_row_type() -> pa.StructType:
    """One `language_persistent` row."""
    return pa.struct(
        [
            pa.field("role", pa.string(), nullable=False),
            pa.field("content", pa.string()),
            pa.field("style", pa.string()),
            pa.field("timestamp", pa.float32(), nullable=False),
            pa.field("camera", pa.string()),
            pa.field("tool_calls", pa.list_(_json_type())),
        ]
    )


def event_row_type() -> pa.StructType:
    """One `language_events` row (no timestamp: the frame it sits on is the moment)."""
    return pa.struct(
        [
            pa.field("role", pa.string(), nullable=False),
            pa.field("content", pa.string()),
            pa.field("style", pa.string()),
            pa.field("camera", pa.string()),
            pa.field("tool_calls", pa.list_(_json_type())),
        ]
    )
