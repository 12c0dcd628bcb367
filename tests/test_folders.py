"""Output folders (`lilac_robot.folders`): staged, marked, replaced only when they are still
exactly what lilac-robot wrote, and a killed writer's staging folder cleaned by the next one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from lilac_robot.errors import UserInputError
from lilac_robot.folders import MARKER_FILE, STAGING_LOCK, atomic_directory, make_new_folder, require_committed


def _write(folder: Path, **files: str) -> None:
    for name, text in files.items():
        (folder / name).write_text(text)


def _hidden(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def test_failed_directory_leaves_nothing_behind(tmp_path: Path):
    with pytest.raises(RuntimeError):
        with atomic_directory(tmp_path / "out", "run") as staging:
            _write(staging, x="1")
            raise RuntimeError("crash")
    assert list(tmp_path.iterdir()) == []


def test_existing_directory_is_refused_before_writing(tmp_path: Path):
    (tmp_path / "out").mkdir()
    with pytest.raises(UserInputError, match="already exists"):
        with atomic_directory(tmp_path / "out", "run"):
            pytest.fail("the body must not run")


def test_a_finished_folder_carries_its_marker_and_no_lock(tmp_path: Path):
    with atomic_directory(tmp_path / "run", "run") as staging:
        _write(staging, **{"a.json": "{}"})
        (staging / "sub").mkdir()
        _write(staging / "sub", b="2")
    marker = json.loads((tmp_path / "run" / MARKER_FILE).read_text())
    assert marker["kind"] == "run" and marker["entries"] == ["a.json", "sub", "sub/b"]
    assert not (tmp_path / "run" / STAGING_LOCK).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_replace_swaps_a_folder_it_wrote(tmp_path: Path):
    target = tmp_path / "run"
    with atomic_directory(target, "run") as staging:
        _write(staging, **{"weights": "old"})
    with atomic_directory(target, "run", replace=True) as staging:
        _write(staging, **{"weights": "new", "extra": "x"})
    assert (target / "weights").read_text() == "new" and (target / "extra").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"], "the old folder is gone, no staging is left"


@pytest.mark.parametrize("case", ["added-file", "other-kind", "no-marker", "damaged-marker", "a-file"])
def test_replace_refuses_what_it_did_not_write_and_leaves_it_untouched(tmp_path: Path, case: str):
    target = tmp_path / "out"
    if case == "a-file":
        target.write_text("notes")
    elif case == "no-marker":
        target.mkdir()
        _write(target, **{"dataset.json": "{}", "NOTES.txt": "mine"})
    else:
        with atomic_directory(target, "dataset" if case == "other-kind" else "run") as staging:
            _write(staging, **{"config.json": "{}"})
        if case == "added-file":
            (target / "eval").mkdir()
            _write(target / "eval", **{"results.json": "{}"})
        if case == "damaged-marker":
            (target / MARKER_FILE).write_text("{not json")
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    with pytest.raises(UserInputError, match="cannot be replaced.*left untouched"):
        with atomic_directory(target, "run", replace=True):
            pytest.fail("the body must not run")
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before


def test_a_folder_from_before_markers_is_replaced_only_if_it_holds_just_its_kinds_files(tmp_path: Path):
    legacy = tmp_path / "lilac-demo"
    legacy.mkdir()
    _write(legacy, **{"episode.json": "{}", "trajectory.png": "png"})
    with atomic_directory(legacy, "demo output", replace=True, legacy_files=("episode.json", "trajectory.png", "demo.mp4")) as staging:
        _write(staging, **{"episode.json": "new"})
    assert (legacy / "episode.json").read_text() == "new" and not (legacy / "trajectory.png").exists()
    _write(legacy, **{"mine.txt": "keep"})
    with pytest.raises(UserInputError, match="cannot be replaced"):
        with atomic_directory(legacy, "demo output", replace=True, legacy_files=("episode.json",)):
            pass
    assert (legacy / "mine.txt").read_text() == "keep"


def test_outputs_overlapping_inputs_or_the_working_folder_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    data = tmp_path / "data"
    data.mkdir()
    with pytest.raises(UserInputError, match="lies inside the input"):
        with atomic_directory(data / "run", "run", inputs=[data]):
            pass
    with pytest.raises(UserInputError, match="contains the input"):
        with atomic_directory(tmp_path, "run", replace=True, inputs=[data]):
            pass
    (tmp_path / "link").symlink_to(data)
    with pytest.raises(UserInputError, match="lies inside the input"):
        with atomic_directory(tmp_path / "link" / "run", "run", inputs=[data]):
            pass
    monkeypatch.chdir(data)
    with pytest.raises(UserInputError, match="folder you are working in"):
        with atomic_directory(Path("."), "run", replace=True):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "link"] and not list(data.iterdir())


def test_links_and_impossible_parents_are_one_sentence(tmp_path: Path):
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere" / "x")
    with pytest.raises(UserInputError, match="symbolic link"):
        with atomic_directory(tmp_path / "dangling", "dataset"):
            pass
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserInputError, match="cannot create the folder"):
        with atomic_directory(tmp_path / "file" / "out", "dataset"):
            pass
    with pytest.raises(UserInputError, match="cannot create"):
        make_new_folder(Path("/proc/lilac-robot-test/out"))  # unwritable even for root
    assert not (tmp_path / "nowhere").exists()


def test_a_folder_that_appears_meanwhile_wins_and_is_left_untouched(tmp_path: Path):
    target = tmp_path / "out"
    with pytest.raises(UserInputError, match="appeared while"):
        with atomic_directory(target, "run") as staging:
            _write(staging, mine="1")
            target.mkdir()  # another process got there first
            _write(target, theirs="2")
    assert [p.name for p in target.iterdir()] == ["theirs"]
    assert _hidden(tmp_path) == []


def test_two_processes_racing_for_a_new_folder_one_wins(tmp_path: Path):
    make_new_folder(tmp_path / "d")
    with pytest.raises(UserInputError, match="already exists"):
        make_new_folder(tmp_path / "d")


_HOLDER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from lilac_robot.folders import atomic_directory
    with atomic_directory(Path(sys.argv[1]), "run") as staging:
        (staging / "half.bin").write_bytes(b"x" * 1000)
        print(staging, flush=True)
        time.sleep(120)
    """
)


def test_a_killed_writers_staging_folder_is_removed_by_the_next_writer_and_a_live_one_is_not(tmp_path: Path):
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(tmp_path / "first")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None
        staging = Path(holder.stdout.readline().strip())
        assert staging.parent == tmp_path and staging.name.startswith(".first.")
        with atomic_directory(tmp_path / "second", "run") as mine:
            _write(mine, a="1")
        assert staging.is_dir(), "a live writer's staging folder must survive"
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(timeout=30)
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert staging.is_dir(), "SIGKILL leaves the staging folder behind"
    foreign = tmp_path / ".notes.tmp"
    foreign.mkdir()  # hidden and named like ours, but without a lock file: not provably ours
    with atomic_directory(tmp_path / "third", "run") as mine:
        _write(mine, b="2")
    assert not staging.exists() and foreign.is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".notes.tmp", "second", "third"]


def test_a_staging_folder_is_refused_to_every_reader_but_its_own_writer(tmp_path: Path):
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(tmp_path / "first")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None
        staging = Path(holder.stdout.readline().strip())
        with pytest.raises(UserInputError, match="unfinished output"):
            require_committed(staging)  # another process is still writing it
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(timeout=30)
    finally:
        holder.kill()
        holder.wait(timeout=30)
    with pytest.raises(UserInputError, match="unfinished output"):
        require_committed(staging)  # its writer was killed
    with atomic_directory(tmp_path / "second", "run") as mine:
        require_committed(mine)  # the writer reads what it has staged
    require_committed(tmp_path / "second")
    assert not staging.exists(), "and that writer's start removed the killed one's leftovers"
