"""Output folders: built hidden beside their target, renamed into place only when complete, marked
as lilac-robot's, and replaced only while they still hold nothing but what lilac-robot wrote.

    PARENT/.NAME.XXXXXXXX.tmp/        the staging folder `atomic_directory` yields
        .lilac-staging.lock            exclusively flock-ed by the writing process while it lives
    PARENT/NAME/                       the finished folder
        .lilac-robot-output.json       the marker: {"format", "kind", "created_by", "entries": [paths]}

Staging. A process killed before its folder is complete leaves only the hidden staging folder. Its
lock file is created already locked (made under a temporary name, locked, then renamed into the
folder), so a staging folder whose lock file exists and can be locked was provably left by a process
that is gone; the next `atomic_directory` in the same parent deletes it. Nothing else is deleted.

Marker. Written last into the staging folder, it lists every file and folder of the output
(relative paths). `replace=True` replaces an existing TARGET only if its marker names the same
kind and TARGET holds nothing beyond the listed entries; anything else (a dataset, a folder a
person made, a run someone added eval results or notes to) stays untouched and the writer stops
with one sentence before any work. Folders written before markers existed are recognised by
`legacy_files`: a folder holding only regular files of those names.

Commit. rename(2) with RENAME_NOREPLACE puts a new folder in place (a concurrent writer that got
there first wins and the loser is told so); RENAME_EXCHANGE swaps a replaced folder atomically, so
TARGET is at every moment either the old complete folder or the new one. The old one then sits at
the staging path with a held lock (deleted at once, or by the next writer if this one is killed).
Where the kernel lacks renameat2 the folder is renamed in two steps instead.

Reading. A staging folder holds a lock file and no marker until its commit; `require_committed`
refuses it to every reader but the process writing it (its writer reads what it has staged), so
the output of a writer still running, or killed, never loads as valid even when named explicitly.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Final

from lilac_robot import __version__
from lilac_robot.errors import UserInputError
from lilac_robot.io import fsync_directory, make_parent, require_writable_parent, write_json_atomic

MARKER_FILE: Final[str] = ".lilac-robot-output.json"
MARKER_FORMAT: Final[str] = "lilac-robot output"
STAGING_LOCK: Final[str] = ".lilac-staging.lock"
STAGING_SUFFIX: Final[str] = ".tmp"
_RENAME_NOREPLACE: Final[int] = 1
_RENAME_EXCHANGE: Final[int] = 2
_AT_FDCWD: Final[int] = -100
_STAGING_HELD: set[Path] = set()  # the staging folders this process is writing (resolved)


def require_outside(output: Path, inputs: Iterable[Path], what: str = "output") -> None:
    """Refuse an `output` folder that is, lies inside or contains one of `inputs`, or the current folder.

    Paths are compared after resolving symbolic links, so a link cannot hide the overlap.
    """
    resolved = Path(output).resolve()
    for source in inputs:
        source_resolved = Path(source).resolve()
        if resolved == source_resolved or resolved.is_relative_to(source_resolved):
            raise UserInputError(f"the {what} {output} lies inside the input {source}; write it somewhere outside {source}")
        if source_resolved.is_relative_to(resolved):
            raise UserInputError(f"the {what} {output} contains the input {source}; write it somewhere that holds none of the inputs")
    cwd = Path.cwd().resolve()
    if cwd == resolved or cwd.is_relative_to(resolved):
        raise UserInputError(f"the {what} {output} is the folder you are working in (or holds it); give a new folder such as runs/NAME")


def _entries(folder: Path) -> dict[str, str]:
    """Relative path -> 'file' | 'dir' | 'other' of everything under `folder` (links not followed)."""
    found: dict[str, str] = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            relative = str(path.relative_to(folder))
            if path.is_symlink():
                found[relative] = "other"
            elif path.is_dir():
                found[relative] = "dir"
            else:
                found[relative] = "file" if path.is_file() else "other"
    return found


def _why_not_ours(target: Path, kind: str, legacy_files: frozenset[str]) -> str | None:
    """None if `target` is a folder of `kind` holding only what lilac-robot wrote, else the reason."""
    if not target.is_dir() or target.is_symlink():
        return "it is not a folder"
    entries = _entries(target)
    entries.pop(STAGING_LOCK, None)  # a commit killed just before it removed its lock file
    marker = target / MARKER_FILE
    if MARKER_FILE not in entries:
        if entries and all(kind_of == "file" and "/" not in name and name in legacy_files for name, kind_of in entries.items()):
            return None
        return "it has no lilac-robot marker, so lilac-robot did not write it (or wrote it before markers existed)"
    try:
        value = json.loads(marker.read_text(encoding="utf-8"))
        listed = {str(e) for e in value["entries"]}
        marked_kind, marked_format = value["kind"], value["format"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return f"its marker {MARKER_FILE} is damaged"
    if marked_format != MARKER_FORMAT or marked_kind != kind:
        return f"it holds a lilac-robot {marked_kind}, not a {kind}"
    foreign = sorted(set(entries) - listed - {MARKER_FILE})
    if foreign:
        return f"it holds {foreign[0]!r}, which lilac-robot did not write there"
    return None


def check_output_folder(
    target: Path, kind: str, *, replace: bool = False, inputs: Iterable[Path] = (), legacy_files: Iterable[str] = ()
) -> None:
    """Everything `atomic_directory` checks before it starts, for callers that validate before long work.

    `target` must not overlap `inputs` or the current folder (`require_outside`), must not be a
    symbolic link, and must not exist unless `replace` is set and it is a `kind` folder lilac-robot
    wrote (module docstring); its parent must be a writable folder.
    """
    target = Path(target)
    require_outside(target, inputs, what=f"{kind} folder")
    if target.is_symlink():
        raise UserInputError(f"{target} is a symbolic link; give a new folder path, not a link")
    if os.path.lexists(target):
        if not replace:
            raise UserInputError(f"{target} already exists; choose a new output folder or remove it first")
        reason = _why_not_ours(target, kind, frozenset(legacy_files))
        if reason is not None:
            raise UserInputError(
                f"{target} cannot be replaced: {reason}; it was left untouched, so choose another output folder or remove it yourself"
            )
    require_writable_parent(target)


def require_committed(folder: Path) -> None:
    """`UserInputError` if `folder` is a staging folder (lock file, no marker) another process is writing
    or left behind when it was stopped; the process writing it may read it (module docstring, "Reading")."""
    folder = Path(folder)
    if (folder / STAGING_LOCK).exists() and not (folder / MARKER_FILE).exists() and folder.resolve() not in _STAGING_HELD:
        raise UserInputError(
            f"{folder} is the unfinished output of a lilac-robot command that is still running or was stopped; "
            "point at the finished folder instead (the stopped command's leftovers go at the next write beside it)"
        )


def _renameat2(source: Path, destination: Path, flags: int) -> bool:
    """rename(2) with `flags`; False where renameat2 is unavailable (then the caller renames plainly)."""
    libc = ctypes.CDLL(None, use_errno=True)
    function = getattr(libc, "renameat2", None)
    if function is None:
        return False
    if function(_AT_FDCWD, os.fsencode(source), _AT_FDCWD, os.fsencode(destination), flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL):
        return False
    raise OSError(code, os.strerror(code), str(destination))


def _create_locked(folder: Path) -> int:
    """Create folder/STAGING_LOCK already locked by this process; returns its descriptor."""
    fd, partial = tempfile.mkstemp(prefix=f"{STAGING_LOCK}.", dir=folder)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.rename(partial, folder / STAGING_LOCK)
    return fd


def remove_stale_staging(parent: Path) -> list[Path]:
    """Delete the staging folders in `parent` whose writer is gone (module docstring); return them."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in Path(parent).iterdir():
            if not (entry.name.startswith(".") and entry.name.endswith(STAGING_SUFFIX)) or entry.is_symlink() or not entry.is_dir():
                continue
            try:
                fd = os.open(entry / STAGING_LOCK, os.O_RDWR | os.O_NOFOLLOW)
            except OSError:
                continue  # no lock file: not provably ours
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue  # its writer is alive
            try:
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
            finally:
                os.close(fd)
    return removed


def _write_marker(folder: Path, kind: str) -> None:
    entries = sorted(name for name in _entries(folder) if name != STAGING_LOCK)
    write_json_atomic(
        folder / MARKER_FILE, {"format": MARKER_FORMAT, "kind": kind, "created_by": f"lilac-robot {__version__}", "entries": entries}
    )


def _commit(staging: Path, target: Path, kind: str, legacy_files: frozenset[str], replace: bool) -> None:
    """Move the complete `staging` folder to `target` (module docstring, "Commit")."""
    appeared = UserInputError(
        f"{target} appeared while this output was being written (another lilac-robot process?); "
        "it was left untouched, so choose another output folder"
    )
    if os.path.lexists(target) and not replace:
        raise appeared
    if os.path.lexists(target):
        check_output_folder(target, kind, replace=replace, legacy_files=legacy_files)  # it may have changed meanwhile
        old_lock = _create_locked(target)  # travels with the old folder to the staging path
        try:
            if _renameat2(staging, target, _RENAME_EXCHANGE):
                with contextlib.suppress(FileNotFoundError):
                    (target / STAGING_LOCK).unlink()
                shutil.rmtree(staging, ignore_errors=True)
            else:
                old = staging.with_name(f"{staging.name}.old{STAGING_SUFFIX}")
                os.rename(target, old)
                os.rename(staging, target)
                with contextlib.suppress(FileNotFoundError):
                    (target / STAGING_LOCK).unlink()
                shutil.rmtree(old, ignore_errors=True)
        finally:
            os.close(old_lock)
        return
    try:
        if not _renameat2(staging, target, _RENAME_NOREPLACE):
            os.rename(staging, target)
    except OSError as error:
        if error.errno in (errno.EEXIST, errno.ENOTEMPTY):
            raise appeared from None
        raise
    with contextlib.suppress(FileNotFoundError):
        (target / STAGING_LOCK).unlink()


@contextlib.contextmanager
def atomic_directory(
    target: Path, kind: str, *, replace: bool = False, inputs: Iterable[Path] = (), legacy_files: Iterable[str] = ()
) -> Iterator[Path]:
    """Yield a fresh staging folder for `target`; on success mark it and move it into place.

    Everything is checked before the caller's work starts (`check_output_folder`); stale staging
    folders of killed writers in the same parent are deleted first. On any exception (Ctrl-C
    included) the staging folder is removed and `target` is left as it was.
    """
    target = Path(target)
    legacy = frozenset(legacy_files)
    check_output_folder(target, kind, replace=replace, inputs=inputs, legacy_files=legacy)
    parent = make_parent(target)
    remove_stale_staging(parent)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=STAGING_SUFFIX, dir=parent))
    lock = _create_locked(staging)
    _STAGING_HELD.add(staging.resolve())
    try:
        yield staging
        _write_marker(staging, kind)
        _commit(staging, target, kind, legacy, replace)
        fsync_directory(parent)
    finally:
        _STAGING_HELD.discard(staging.resolve())
        shutil.rmtree(staging, ignore_errors=True)
        os.close(lock)


def make_new_folder(target: Path, *, inputs: Iterable[Path] = ()) -> None:
    """Create the empty folder `target` for output written in place (a dataset); exclusive, so of two
    processes racing for one path exactly one succeeds and the other is told the folder exists."""
    target = Path(target)
    require_outside(target, inputs, what="output folder")
    if os.path.lexists(target):
        raise UserInputError(f"{target} already exists; choose a new output folder or remove it first")
    make_parent(target)
    try:
        os.mkdir(target)
    except FileExistsError:
        raise UserInputError(
            f"{target} already exists (another lilac-robot process may be writing it); choose a new output folder"
        ) from None
    except OSError as error:
        raise UserInputError(f"cannot create {target} ({error.strerror}); choose another output folder") from None
