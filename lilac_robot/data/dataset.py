"""The on-disk dataset: a directory of HDF5 episode files plus a JSON manifest (see docs/dataset-format.md).

    DATASET/
      dataset.json              manifest: format name, schema version, tracked-object order
      episodes/000000.hdf5      one complete episode per file, written atomically
      episodes/000001.hdf5
      ...

Each episode file is written to a hidden temporary sibling, fsynced and renamed into place
(`io.atomic_path`), so a writer killed at any moment loses at most the episode it was writing;
readers skip hidden files. One writer at a time holds an exclusive lock on `DATASET/.lock`.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any


from lilac_robot import __version__
from lilac_robot.data.episode import Episode
from lilac_robot.data.episode_file import FORMAT_NAME, SCHEMA_VERSION, check_schema_version, read_episode_file, write_episode_file
from lilac_robot.errors import UserInputError
from lilac_robot.folders import STAGING_LOCK, require_committed
from lilac_robot.io import fsync_directory, require_writable_parent, write_json_atomic
from lilac_robot.versions import warn_if_newer

MANIFEST_NAME = "dataset.json"
EPISODES_DIR = "episodes"
EPISODE_SUFFIX = ".hdf5"
DATASET_KIND = "dataset"  # the output kind of a dataset written whole (`folders.atomic_directory`)


def read_manifest(dataset_dir: Path) -> dict[str, Any]:
    """The parsed `dataset.json` of `dataset_dir`, schema-checked; `UserInputError` if absent or invalid."""
    require_committed(dataset_dir)
    manifest_path = Path(dataset_dir) / MANIFEST_NAME
    if not manifest_path.is_file():
        raise UserInputError(f"{dataset_dir} has no {MANIFEST_NAME}; point at a dataset folder written by lilac data")
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        if manifest["format"] != FORMAT_NAME or not isinstance(manifest["object_names"], list):
            raise ValueError(manifest_path)
        version = int(manifest["schema_version"])
        object_names = tuple(str(n) for n in manifest["object_names"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeDecodeError):
        raise UserInputError(f"{manifest_path} is corrupt (not a valid dataset manifest); restore it or regenerate the dataset") from None
    check_schema_version(version, manifest_path)
    warn_if_newer(manifest.get("created_by"), manifest_path)
    manifest["object_names"] = object_names
    return manifest


def is_complete(manifest: Mapping[str, Any]) -> bool:
    """False while `lilac data generate` has not finished the dataset (it resumes with --resume); datasets
    written whole (import, recording) and datasets older than the flag are complete."""
    return manifest.get("complete", True) is not False


def episode_files(dataset_dir: Path) -> list[Path]:
    """The complete episode files of a dataset, in write order (hidden temporaries and foreign names excluded)."""
    folder = Path(dataset_dir) / EPISODES_DIR
    if not folder.is_dir():
        return []
    numbered = [p for p in folder.iterdir() if p.suffix == EPISODE_SUFFIX and p.stem.isascii() and p.stem.isdigit()]
    return sorted(numbered, key=lambda p: int(p.stem))


def iter_episodes(path: Path) -> Iterator[Episode]:
    """Yield the episodes of a dataset directory (or of a single episode file) in write order."""
    path = Path(path)
    if path.is_file():
        yield read_episode_file(path)
        return
    if not path.is_dir():
        raise UserInputError(f"{path} does not exist; give the folder of a dataset written by lilac data")
    manifest = read_manifest(path)
    for file in episode_files(path):
        episode = read_episode_file(file)
        if episode.object_names != manifest["object_names"]:
            raise UserInputError(
                f"{file} tracks objects {list(episode.object_names)} but its dataset declares {list(manifest['object_names'])}"
            )
        yield episode


def read_episodes(path: Path) -> list[Episode]:
    """All episodes of a dataset directory (or a single episode file), in write order."""
    return list(iter_episodes(path))


def _foreign(path: Path) -> bool:
    """True if the folder holds something, but neither a manifest nor what a starting writer makes."""
    if not path.is_dir() or (path / MANIFEST_NAME).exists():
        return False
    ours = {".lock", EPISODES_DIR, STAGING_LOCK}  # STAGING_LOCK: a dataset built in a staging folder
    return any(p.name not in ours or (p.name == EPISODES_DIR and any(p.iterdir())) for p in path.iterdir())


def check_appendable(path: Path, object_names: Sequence[str]) -> None:
    """`UserInputError` unless an `EpisodeWriter` could append episodes tracking `object_names` to
    `path` (an existing dataset of those objects, or a new folder in a writable place); writes nothing."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise UserInputError(f"{path} is a symbolic link to nothing; choose another output folder")
    if path.exists() and not path.is_dir():
        raise UserInputError(f"{path} is a file, not a dataset folder; choose another output path")
    if _foreign(path):
        raise UserInputError(f"{path} exists and is not a lilac-robot dataset; choose a new output folder")
    if (path / MANIFEST_NAME).exists():
        manifest = read_manifest(path)
        if manifest["object_names"] != tuple(object_names):
            raise UserInputError(f"{path} tracks objects {list(manifest['object_names'])}, not {list(object_names)}; write to a new folder")
    require_writable_parent(path)


class EpisodeWriter:
    """Appends episodes to a dataset directory, one atomic file per episode.

    Use as a context manager. Opening creates the directory and its manifest (with `description`
    and the JSON-serialisable `manifest_extra` keys) if needed; an existing dataset is appended to
    only if its schema version and object order match. The folder's lock is taken before the
    folder is inspected, so of two writers the second is told another one is writing. `write(episode)`
    validates the episode and returns once its file is durable on disk.
    """

    def __init__(
        self, path: Path, object_names: Sequence[str], *, description: str = "", manifest_extra: Mapping[str, Any] | None = None
    ) -> None:
        self.path = Path(path)
        self.object_names = tuple(object_names)
        self.description = description
        self.manifest_extra = dict(manifest_extra or {})
        self.episodes_written = 0
        self._lock_fd: int | None = None
        self._next_index = 0

    def __enter__(self) -> EpisodeWriter:
        check_appendable(self.path, self.object_names)
        try:
            (self.path / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise UserInputError(f"cannot create the dataset folder {self.path} ({error.strerror}); choose another output folder") from None
        self._acquire_lock()
        try:
            self._open_under_lock()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _foreign(self) -> bool:
        return _foreign(self.path)

    def _open_under_lock(self) -> None:
        manifest_path = self.path / MANIFEST_NAME
        if self._foreign():
            raise UserInputError(f"{self.path} exists and is not a lilac-robot dataset; choose a new output folder")
        self._remove_stale_temporaries()
        if manifest_path.exists():
            manifest = read_manifest(self.path)
            if manifest["object_names"] != self.object_names:
                raise UserInputError(
                    f"{self.path} tracks objects {list(manifest['object_names'])}, not {list(self.object_names)}; write to a new folder"
                )
        else:
            write_json_atomic(
                manifest_path,
                {
                    "format": FORMAT_NAME,
                    "schema_version": SCHEMA_VERSION,
                    "object_names": list(self.object_names),
                    "created_by": f"lilac-robot {__version__}",
                    "description": self.description,
                    **self.manifest_extra,
                },
            )
        existing = episode_files(self.path)
        self._next_index = int(existing[-1].stem) + 1 if existing else 0

    def _acquire_lock(self) -> None:
        fd = os.open(self.path / ".lock", os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UserInputError(f"another process is writing to {self.path}; wait for it to finish or choose another folder") from None
        self._lock_fd = fd

    def _remove_stale_temporaries(self) -> None:
        # Left by a writer killed mid-file (an episode or the manifest); we hold the lock, so nobody else owns them.
        for pattern_folder, pattern in ((self.path / EPISODES_DIR, f".*{EPISODE_SUFFIX}.*.tmp"), (self.path, f".{MANIFEST_NAME}.*.tmp")):
            for leftover in pattern_folder.glob(pattern):
                with contextlib.suppress(FileNotFoundError):
                    leftover.unlink()

    @property
    def next_index(self) -> int:
        """The number the next episode file gets (= the episodes in the folder, numbered from 0)."""
        return self._next_index

    def _require_open(self) -> None:
        if self._lock_fd is None:
            raise RuntimeError("EpisodeWriter used outside its `with` block")

    def write(self, episode: Episode) -> Path:
        """Validate and durably store `episode`; returns its file."""
        self._require_open()
        if tuple(episode.object_names) != self.object_names:
            raise UserInputError(f"episode tracks objects {list(episode.object_names)} but the dataset tracks {list(self.object_names)}")
        target = self.path / EPISODES_DIR / f"{self._next_index:06d}{EPISODE_SUFFIX}"
        write_episode_file(target, episode)
        self._next_index += 1
        self.episodes_written += 1
        return target

    def update_manifest(self, **fields: Any) -> None:
        """Rewrite the manifest atomically with `fields` set (e.g. complete=True when a plan is done)."""
        self._require_open()
        manifest = json.loads((self.path / MANIFEST_NAME).read_text(encoding="utf-8"))
        write_json_atomic(self.path / MANIFEST_NAME, {**manifest, **fields})

    def truncate(self, keep: int) -> None:
        """Delete the episode files numbered `keep` and above (last first), so writing continues at `keep`."""
        self._require_open()
        for file in reversed(episode_files(self.path)):
            if int(file.stem) >= keep:
                file.unlink()
        fsync_directory(self.path / EPISODES_DIR)
        self._next_index = keep

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None
