# Exercised by tests/test_lerobot.py
"""`lilac data export DATASET --format lerobot --out DIR`: a lilac dataset as a LeRobotDataset v3.0.

The layout and every column are described in `data.lerobot_format`. Written with pyarrow and the
project's ffmpeg (imageio-ffmpeg); no dependency on the `lerobot` package. The whole folder is
built beside `DIR` and renamed into place when complete (`folders.atomic_directory`, kind
`LEROBOT_KIND`), so a failed or interrupted export leaves nothing behind; `DIR` may not lie inside
the dataset.

Statistics (`meta/stats.json`, and per episode in `meta/episodes`): `data.lerobot_stats`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lilac_robot import __version__
from lilac_robot.data import lerobot_format as fmt
from lilac_robot.data.lerobot_stats import (
    BOOKKEEPING,
    bookkeeping_statistics,
    image_statistics,
    merge_image_statistics,
    row_stats,
    statistics,
)
from lilac_robot.data.dataset import read_episodes, read_manifest
from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.intents import TASK_IDS
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.io import write_json_atomic

LEROBOT_KIND = "lerobot-dataset"


@dataclass(frozen=True)
class ExportSummary:
    """What an export wrote."""

    episodes: int
    frames: int
    tasks: int
    language_events: int
    videos: tuple[str, ...]


def _fps(episodes: Sequence[Episode], where: Path) -> int:
    rates = sorted({float(e.control_rate_hz) for e in episodes})
    if len(rates) != 1:
        raise UserInputError(f"{where} mixes control rates {rates} Hz; a LeRobot dataset has one fps, so export episodes of one rate")
    if not float(rates[0]).is_integer():
        raise UserInputError(f"{where} is recorded at {rates[0]} Hz; LeRobot needs a whole number of frames per second")
    return int(rates[0])


def _utterance_texts(episode: Episode) -> list[str]:
    return [u.text for u in episode.utterances]


def _task(episode: Episode) -> str:
    """The episode's LeRobot task: its first utterance, or its intent id when it has none."""
    return episode.utterances[0].text if episode.utterances else episode.intent


def _frame_arrays(episode: Episode) -> dict[str, np.ndarray]:
    state = np.concatenate([episode.joint_positions, episode.gripper_width[:, None], episode.ee_position, episode.ee_quat], axis=1)
    action = np.concatenate([episode.actions_ee_delta, episode.actions_joint_delta, episode.gripper_command[:, None]], axis=1)
    environment = episode.object_positions.reshape(episode.num_steps, -1)
    return {fmt.STATE_KEY: state, fmt.ENVIRONMENT_KEY: environment, fmt.ACTION_KEY: action}


def _language_rows(episode: Episode) -> tuple[list[dict], list[dict]]:
    """(persistent rows for every frame, event rows of frame 0) of the layout in `lerobot_format`."""
    persistent = [
        {"role": "user", "content": text, "style": fmt.TASK_AUG_STYLE, "timestamp": 0.0, "camera": None, "tool_calls": None}
        for text in _utterance_texts(episode)
    ]
    events = []
    if episode.intent not in TASK_IDS and episode.utterances:
        events.append(
            {"role": "user", "content": episode.utterances[0].text, "style": fmt.INTERJECTION_STYLE, "camera": None, "tool_calls": None}
        )
    return persistent, events


def _fixed(values: np.ndarray, dtype: pa.DataType) -> pa.FixedSizeListArray:
    values = np.ascontiguousarray(values)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=dtype), values.shape[1])


def _language_array(rows: list[list[dict]], row_type: pa.StructType) -> pa.Array:
    """A language column: built with plain-string tool calls (pyarrow cannot convert Python objects
    to its JSON extension type directly), then cast to LeRobot's row type."""
    plain = pa.struct([f if f.name != "tool_calls" else pa.field("tool_calls", pa.list_(pa.string())) for f in row_type])
    return pa.array(rows, type=pa.list_(plain)).cast(pa.list_(row_type))


def _vector_feature(dtype: str, names: Sequence[str]) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [len(names)], "names": list(names)}


def _scalar_feature(dtype: str) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [1], "names": None}


def _features(dtype: str, object_names: Sequence[str], cameras: Sequence[str], video_info: dict[str, dict]) -> dict[str, Any]:
    features: dict[str, Any] = {
        fmt.STATE_KEY: _vector_feature(dtype, fmt.STATE_NAMES),
        fmt.ENVIRONMENT_KEY: _vector_feature(dtype, fmt.environment_names(tuple(object_names))),
        fmt.ACTION_KEY: _vector_feature(dtype, fmt.ACTION_NAMES),
        fmt.INTERVENTION_KEY: _scalar_feature("bool"),
        fmt.LANGUAGE_PERSISTENT: {"dtype": "language", "shape": [1], "names": None},
        fmt.LANGUAGE_EVENTS: {"dtype": "language", "shape": [1], "names": None},
    }
    for camera in cameras:
        info = video_info[camera]
        features[fmt.IMAGE_KEY_PREFIX + camera] = {
            "dtype": "video",
            "shape": [info["video.height"], info["video.width"], 3],
            "names": ["height", "width", "channels"],
            "info": info,
        }
    features |= {
        "timestamp": _scalar_feature("float32"),
        "frame_index": _scalar_feature("int64"),
        "episode_index": _scalar_feature("int64"),
        "index": _scalar_feature("int64"),
        "task_index": _scalar_feature("int64"),
    }
    return features


def _tasks_table(tasks: Sequence[str]) -> pa.Table:
    """meta/tasks.parquet as pandas writes a frame indexed by task (LeRobot reads it with pandas)."""
    table = pa.table({"task_index": pa.array(range(len(tasks)), type=pa.int64()), "task": pa.array(list(tasks), type=pa.string())})
    pandas_metadata = {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}
        ],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_metadata).encode()})


class _Videos:
    """Renders every episode for each camera into one MP4 per camera (episodes one after another)."""

    def __init__(self, cameras: Sequence[str], fps: int, root: Path) -> None:
        import imageio_ffmpeg

        from lilac_robot.data.episode_video import VIDEO_HEIGHT, VIDEO_WIDTH, EpisodeFilm

        self.cameras = tuple(cameras)
        self.fps = fps
        self.paths = {
            camera: root / fmt.VIDEO_PATH.format(video_key=fmt.IMAGE_KEY_PREFIX + camera, chunk_index=0, file_index=0) for camera in cameras
        }
        self.films = {camera: EpisodeFilm(camera) for camera in cameras}
        self.writers = {}
        for camera, path in self.paths.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            writer = imageio_ffmpeg.write_frames(
                str(path),
                (VIDEO_WIDTH, VIDEO_HEIGHT),
                fps=fps,
                codec="libx264",
                pix_fmt_out="yuv420p",
                macro_block_size=8,
                output_params=["-g", "1"],
            )
            writer.send(None)
            self.writers[camera] = writer
        self.frames_written = 0
        self.size = (VIDEO_HEIGHT, VIDEO_WIDTH)

    def add(self, episode: Episode, where: str) -> dict[str, Any]:
        """Render and encode one episode; returns its videos/... metadata and per-camera statistics."""
        start = self.frames_written / self.fps
        columns: dict[str, Any] = {}
        for camera in self.cameras:
            frames = np.stack(list(self.films[camera].frames(episode, where)))
            for frame in frames:
                self.writers[camera].send(np.ascontiguousarray(frame))
            key = fmt.IMAGE_KEY_PREFIX + camera
            columns |= {
                f"videos/{key}/chunk_index": 0,
                f"videos/{key}/file_index": 0,
                f"videos/{key}/from_timestamp": start,
                f"videos/{key}/to_timestamp": start + episode.num_steps / self.fps,
                f"stats/{key}": image_statistics(frames[:: max(1, len(frames) // 20)]),
            }
        self.frames_written += episode.num_steps
        return columns

    def close(self) -> dict[str, dict]:
        """Finish every file; returns each camera's `info` block for info.json."""
        for writer in self.writers.values():
            writer.close()
        for film in self.films.values():
            film.close()
        height, width = self.size
        return {
            camera: {
                "video.height": height,
                "video.width": width,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": self.fps,
                "video.channels": 3,
                "has_audio": False,
            }
            for camera in self.cameras
        }


def export_lerobot(
    dataset: Path, out: Path, *, dtype: str = "float32", cameras: Sequence[str] = (), progress: bool = True
) -> ExportSummary:
    """Write the lilac dataset at `dataset` as a new LeRobotDataset v3.0 folder `out` (see the module docstring)."""
    from tqdm import tqdm

    if dtype not in fmt.DTYPES:
        raise UserInputError(f"--dtype must be one of {', '.join(fmt.DTYPES)}, got {dtype!r}")
    check_output_folder(Path(out), LEROBOT_KIND, inputs=[dataset])  # before reading, so a bad --out costs nothing
    manifest = read_manifest(dataset)
    episodes = read_episodes(dataset)
    if not episodes:
        raise UserInputError(f"{dataset} has no episodes to export")
    fps = _fps(episodes, dataset)
    if cameras:
        from lilac_robot.world.scene_build import CAMERAS

        unknown = [c for c in cameras if c not in CAMERAS]
        if unknown:
            raise UserInputError(f"unknown camera {unknown[0]!r}; choose from {', '.join(CAMERAS)}")
        unseeded = next((i for i, e in enumerate(episodes) if e.seed is None), None)
        if unseeded is not None:
            raise UserInputError(
                f"episode {unseeded} of {dataset} has no scene seed (it was not simulated), so --video cannot render it; export without --video"
            )
    float_type = pa.float32() if dtype == "float32" else pa.float64()
    object_names = tuple(manifest["object_names"])

    with atomic_directory(Path(out), LEROBOT_KIND, inputs=[dataset]) as root:
        tasks: dict[str, int] = {}
        frame_columns: dict[str, list] = {key: [] for key in (fmt.STATE_KEY, fmt.ENVIRONMENT_KEY, fmt.ACTION_KEY)}
        persistent_rows, event_rows = [], []
        bookkeeping: dict[str, list[np.ndarray]] = {name: [] for name in BOOKKEEPING}
        episode_rows: list[dict[str, Any]] = []
        videos = _Videos(cameras, fps, root) if cameras else None
        total, events = 0, 0
        try:
            for index, episode in enumerate(tqdm(episodes, desc="exporting episodes", unit="episode", disable=not progress)):
                arrays = {
                    key: value.astype(np.float32 if dtype == "float32" else np.float64) for key, value in _frame_arrays(episode).items()
                }
                for key, value in arrays.items():
                    frame_columns[key].append(value)
                task = _task(episode)
                task_index = tasks.setdefault(task, len(tasks))
                persistent, first_events = _language_rows(episode)
                steps = episode.num_steps
                persistent_rows.extend([persistent] * steps)
                event_rows.extend([first_events] + [[] for _ in range(steps - 1)])
                events += len(first_events)
                columns = {
                    "timestamp": (np.arange(steps) / fps).astype(np.float32),
                    "frame_index": np.arange(steps),
                    "episode_index": np.full(steps, index),
                    "index": np.arange(total, total + steps),
                    "task_index": np.full(steps, task_index),
                }
                for name, values in columns.items():
                    bookkeeping[name].append(values)
                stats = {key: statistics(value) for key, value in arrays.items()} | bookkeeping_statistics(columns)
                row: dict[str, Any] = {
                    "episode_index": index,
                    "tasks": [task],
                    "length": steps,
                    "data/chunk_index": 0,
                    "data/file_index": 0,
                    "dataset_from_index": total,
                    "dataset_to_index": total + steps,
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                    "lilac/intent": episode.intent,
                    "lilac/utterance_intents": [u.intent for u in episode.utterances],
                    "lilac/source": episode.source,
                    "lilac/seed": episode.seed,
                    "lilac/metadata": json.dumps(episode.metadata, sort_keys=True),
                }
                if videos is not None:
                    video_columns = videos.add(episode, f"episode {index} of {dataset}")
                    stats |= {k.removeprefix("stats/"): v for k, v in video_columns.items() if k.startswith("stats/")}
                    row |= {k: v for k, v in video_columns.items() if not k.startswith("stats/")}
                row |= {
                    f"stats/{feature}/{name}": value for feature, feature_stats in stats.items() for name, value in feature_stats.items()
                }
                episode_rows.append(row)
                total += steps
        finally:
            video_info = videos.close() if videos is not None else {}

        data = {key: np.concatenate(parts) for key, parts in frame_columns.items()}
        frame_bookkeeping = {name: np.concatenate(parts) for name, parts in bookkeeping.items()}
        table = pa.table(
            {
                fmt.STATE_KEY: _fixed(data[fmt.STATE_KEY], float_type),
                fmt.ENVIRONMENT_KEY: _fixed(data[fmt.ENVIRONMENT_KEY], float_type),
                fmt.ACTION_KEY: _fixed(data[fmt.ACTION_KEY], float_type),
                fmt.INTERVENTION_KEY: pa.array(np.zeros(total, dtype=bool)),
                fmt.LANGUAGE_PERSISTENT: _language_array(persistent_rows, fmt.persistent_row_type()),
                fmt.LANGUAGE_EVENTS: _language_array(event_rows, fmt.event_row_type()),
                **{
                    name: pa.array(values, type=pa.float32() if name == "timestamp" else pa.int64())
                    for name, values in frame_bookkeeping.items()
                },
            }
        )
        data_path = root / fmt.DATA_PATH.format(chunk_index=0, file_index=0)
        data_path.parent.mkdir(parents=True)
        pq.write_table(table, data_path, compression="snappy")
        episodes_path = root / fmt.EPISODES_PATH.format(chunk_index=0, file_index=0)
        episodes_path.parent.mkdir(parents=True)
        episode_table = pa.Table.from_pylist(episode_rows)
        episode_table = episode_table.set_column(
            episode_table.schema.get_field_index("lilac/seed"),
            "lilac/seed",
            pa.array([r["lilac/seed"] for r in episode_rows], type=pa.int64()),
        )
        pq.write_table(episode_table, episodes_path, compression="snappy")
        pq.write_table(_tasks_table(list(tasks)), root / fmt.TASKS_PATH)

        all_stats = {key: statistics(value) for key, value in data.items()} | bookkeeping_statistics(frame_bookkeeping)
        for camera in cameras:
            key = fmt.IMAGE_KEY_PREFIX + camera
            all_stats[key] = merge_image_statistics([row_stats(row, key) for row in episode_rows])
        write_json_atomic(root / fmt.STATS_PATH, all_stats)
        info = {
            "codebase_version": fmt.CODEBASE_VERSION,
            "robot_type": fmt.ROBOT_TYPE,
            "fps": fps,
            "total_episodes": len(episodes),
            "total_frames": total,
            "total_tasks": len(tasks),
            "chunks_size": fmt.CHUNKS_SIZE,
            "data_files_size_in_mb": fmt.DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": fmt.VIDEO_FILES_SIZE_IN_MB,
            "data_path": fmt.DATA_PATH,
            "video_path": fmt.VIDEO_PATH if cameras else None,
            "features": _features(dtype, object_names, cameras, video_info),
            "splits": {"train": f"0:{len(episodes)}"},
        }
        write_json_atomic(root / fmt.INFO_PATH, info)
        write_json_atomic(
            root / fmt.LILAC_MANIFEST_PATH, {**manifest, "object_names": list(object_names), "exported_by": f"lilac-robot {__version__}"}
        )
    return ExportSummary(len(episodes), total, len(tasks), events, tuple(cameras))
