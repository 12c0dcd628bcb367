from pathlib import Path

import pytest

from lilac_robot.errors import UserInputError
from lilac_robot.io import atomic_directory, atomic_path, write_json_atomic


def test_failed_write_leaves_the_old_file_intact(tmp_path: Path):
    target = tmp_path / "a.json"
    write_json_atomic(target, {"v": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
    assert target.read_text().strip().startswith("{") and '"v": 1' in target.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_failed_directory_leaves_nothing_behind(tmp_path: Path):
    with pytest.raises(RuntimeError):
        with atomic_directory(tmp_path / "out") as tmp:
            (tmp / "x").write_text("1")
            raise RuntimeError("crash")
    assert list(tmp_path.iterdir()) == []


def test_existing_directory_is_refused_before_writing(tmp_path: Path):
    (tmp_path / "out").mkdir()
    with pytest.raises(UserInputError, match="already exists"):
        with atomic_directory(tmp_path / "out"):
            pass


def test_unwritable_parent_is_one_sentence(tmp_path: Path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UserInputError, match="cannot create the folder"):
        write_json_atomic(blocker / "sub" / "a.json", {})
