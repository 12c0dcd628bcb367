# Exercised by tests/test_dataset.py, tests/test_faults_files.py
"""One episode file: the HDF5 layout of docs/dataset-format.md, written atomically and read with
every array's link, type and declared size checked before it is read (external links never
followed); `UserInputError` naming the file for any problem.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from lilac_robot.data.episode import MAX_EPISODE_STEPS, Episode, Utterance
from lilac_robot.errors import UserInputError
from lilac_robot import __version__
from lilac_robot.io import atomic_path

SCHEMA_VERSION = 1
FORMAT_NAME = "lilac-robot episodes"


def check_schema_version(version: int, where: Path) -> None:
    """`UserInputError` unless `where` (a manifest or episode file) declares a schema this code reads."""
    if version > SCHEMA_VERSION:
        raise UserInputError(
            f"{where} uses dataset schema version {version}, newer than the {SCHEMA_VERSION} this lilac-robot "
            f"{__version__} reads; upgrade lilac-robot to open it"
        )
    if version < 1:
        raise UserInputError(f"{where} declares an invalid schema version {version}; it is not a lilac-robot dataset")


# HDF5 dataset path inside an episode file -> Episode attribute.
_ARRAY_KEYS: dict[str, str] = {
    "obs/joint_positions": "joint_positions",
    "obs/ee_position_base": "ee_position",
    "obs/ee_quat_base": "ee_quat",
    "obs/gripper_width": "gripper_width",
    "obs/object_positions_base": "object_positions",
    "actions/ee_delta": "actions_ee_delta",
    "actions/joint_delta": "actions_joint_delta",
    "actions/gripper_command": "gripper_command",
}


INTERVENTION_KEY = "actions/intervention"  # optional (T,) 0/1: steps a person or the expert had taken over
MAX_UTTERANCES = 10_000
MAX_OBJECTS = 1_000
# Bounds a file's declared sizes before anything is allocated (a tiny compressed file can declare huge arrays).
MAX_ARRAY_ELEMENTS = MAX_EPISODE_STEPS * 64


def _write_strings(group: h5py.Group, name: str, values: Sequence[str]) -> None:
    group.create_dataset(name, data=np.array(list(values), dtype=object), dtype=h5py.string_dtype("utf-8"))


def write_episode_file(path: Path, episode: Episode) -> None:
    """Write one validated episode to `path` atomically (temporary file, fsync, rename)."""
    episode.validate(where=f"episode for {path.name}")
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as handle:
            handle.attrs["format"] = FORMAT_NAME
            handle.attrs["schema_version"] = SCHEMA_VERSION
            handle.attrs["intent"] = episode.intent
            handle.attrs["source"] = episode.source
            handle.attrs["control_rate_hz"] = float(episode.control_rate_hz)
            handle.attrs["num_steps"] = episode.num_steps
            handle.attrs["object_names"] = json.dumps(list(episode.object_names))
            handle.attrs["metadata"] = json.dumps(episode.metadata, sort_keys=True)
            if episode.seed is not None:
                handle.attrs["seed"] = int(episode.seed)
            for key, attribute in _ARRAY_KEYS.items():
                handle.create_dataset(key, data=np.asarray(getattr(episode, attribute), dtype=np.float64))
            if episode.intervention is not None:
                handle.create_dataset(INTERVENTION_KEY, data=np.asarray(episode.intervention, dtype=np.uint8))
            language = handle.create_group("language")
            _write_strings(language, "text", [u.text for u in episode.utterances])
            _write_strings(language, "intent", [u.intent for u in episode.utterances])
            language.create_dataset("alpha", data=np.array([u.alpha for u in episode.utterances], dtype=np.float64))


class _EpisodeFileReader:
    """Reads one episode file defensively: only data stored in the file itself (no external or soft
    links, virtual or external datasets), sizes checked before reading, types checked after."""

    def __init__(self, handle: h5py.File, path: Path) -> None:
        self.handle = handle
        self.path = path

    def fail(self, problem: str) -> UserInputError:
        return UserInputError(f"{self.path} {problem}; delete it or regenerate the episode")

    def dataset(self, key: str) -> h5py.Dataset:
        node: h5py.Group | h5py.Dataset = self.handle
        for part in key.split("/"):
            link = node.get(part, getlink=True) if isinstance(node, h5py.Group) else None
            if link is None:
                raise self.fail(f"has no {key}")
            if not isinstance(link, h5py.HardLink):
                raise self.fail(f"links {key} elsewhere ({type(link).__name__}); lilac-robot reads only data stored in the file itself")
            node = node[part]
        if not isinstance(node, h5py.Dataset) or node.is_virtual or node.external is not None:
            raise self.fail(f"stores {key} as something other than a plain array in the file")
        if node.ndim == 0 or node.size > MAX_ARRAY_ELEMENTS or node.shape[0] > max(MAX_EPISODE_STEPS, MAX_UTTERANCES):
            raise self.fail(f"has {key} of shape {node.shape}; it must be per-step rows of at most {MAX_EPISODE_STEPS} steps")
        return node

    def numbers(self, key: str) -> np.ndarray:
        dataset = self.dataset(key)
        if dataset.dtype.kind not in "fiu":
            raise self.fail(f"has {key} of type {dataset.dtype}; it must hold real numbers")
        return np.asarray(dataset[()], dtype=np.float64)

    def strings(self, key: str) -> list[str]:
        dataset = self.dataset(key)
        if h5py.check_string_dtype(dataset.dtype) is None or dataset.ndim != 1:
            raise self.fail(f"has {key} of type {dataset.dtype} and shape {dataset.shape}; it must be a list of strings")
        return [t.decode("utf-8") if isinstance(t, bytes) else str(t) for t in dataset[()]]

    def text_attribute(self, name: str) -> str:
        value = self.handle.attrs[name]
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        if not isinstance(value, str):
            raise self.fail(f"has a {name} attribute of type {type(value).__name__}; it must be a string")
        return value

    def number_attribute(self, name: str) -> float:
        value = self.handle.attrs[name]
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
            raise self.fail(f"has a {name} attribute of type {type(value).__name__}; it must be a real number")
        return float(value)

    def json_attribute(self, name: str, kind: type) -> Any:
        value = json.loads(self.text_attribute(name))
        if not isinstance(value, kind):
            raise self.fail(f"has a {name} attribute holding a JSON {type(value).__name__}; it must be a JSON {kind.__name__}")
        return value

    def episode(self) -> Episode:
        version = self.number_attribute("schema_version")
        if version != int(version):
            raise self.fail(f"declares schema version {version}; it is not a lilac-robot episode")
        check_schema_version(int(version), self.path)
        arrays = {attribute: self.numbers(key) for key, attribute in _ARRAY_KEYS.items()}
        texts, intents = self.strings("language/text"), self.strings("language/intent")
        alphas = self.numbers("language/alpha")
        if not len(texts) == len(intents) == alphas.shape[0] or alphas.ndim != 1:
            raise self.fail(f"has {len(texts)} utterances, {len(intents)} intents and {alphas.shape} alphas; they must match")
        object_names = self.json_attribute("object_names", list)
        if len(object_names) > MAX_OBJECTS or not all(isinstance(n, str) for n in object_names):
            raise self.fail("has object_names that are not a list of names")
        seed = None
        if "seed" in self.handle.attrs:
            seed_value = self.number_attribute("seed")
            if seed_value != int(seed_value) or seed_value < 0:
                raise self.fail(f"has seed {seed_value}; a seed is a non-negative integer")
            seed = int(seed_value)
        intervention = None
        if self.handle["actions"].get("intervention", getlink=True) is not None:  # optional; `numbers` checks the link
            flags = self.numbers(INTERVENTION_KEY)
            if flags.ndim != 1 or not np.isin(flags, (0.0, 1.0)).all():
                raise self.fail(f"has {INTERVENTION_KEY} that is not one 0 or 1 per step")
            intervention = flags.astype(bool)
        return Episode(
            intent=self.text_attribute("intent"),
            source=self.text_attribute("source"),  # type: ignore[arg-type]  # validated by the caller
            control_rate_hz=self.number_attribute("control_rate_hz"),
            object_names=tuple(object_names),
            utterances=[Utterance(text, intent, float(alpha)) for text, intent, alpha in zip(texts, intents, alphas, strict=True)],
            seed=seed,
            metadata=self.json_attribute("metadata", dict),
            intervention=intervention,
            **arrays,
        )


def read_episode_file(path: Path) -> Episode:
    """Read and validate one episode file; `UserInputError` naming the file for any problem."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as handle:
            episode = _EpisodeFileReader(handle, path).episode()
    except UserInputError:
        raise
    except FileNotFoundError:
        raise UserInputError(f"{path} does not exist; check the dataset path") from None
    except (OSError, KeyError, ValueError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserInputError(
            f"{path} is corrupt or truncated ({type(error).__name__}: {error}); delete it or regenerate the episode"
        ) from None
    episode.validate(where=str(path))
    return episode
