"""`lilac world ...` as a person runs it (real subprocesses, real rendering)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def _lilac(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, timeout=300)


def test_render_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "scene.png"
    result = _lilac("world", "render", "--task", "pour-coffee", "--seed", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_expert_prints_one_json_line_per_task(tmp_path: Path) -> None:
    result = _lilac("world", "expert", "--task", "pick-cereal", "--seeds", "1")
    assert result.returncode == 0, result.stderr
    line = json.loads(result.stdout.strip())
    assert line["task"] == "pick-cereal" and line["n"] == 1 and line["success_rate"] == 1.0


@pytest.mark.parametrize(
    "args",
    [
        ("world", "render", "--task", "juggle", "--out", "x.png"),
        ("world", "render", "--task", "pick-banana", "--seed", "-3", "--out", "x.png"),
        ("world", "render", "--task", "pick-banana", "--out", "/proc/nowhere/x.png"),
        ("world", "expert", "--task", "pick-banana,juggle", "--seeds", "1"),
        ("world", "expert", "--task", "pick-banana", "--seeds", "1", "--rate", "7"),
    ],
)
def test_bad_input_is_one_sentence_exit_2_and_writes_nothing(tmp_path: Path, args: tuple[str, ...]) -> None:
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert result.returncode == 2
    assert result.stderr.startswith("lilac: ") and result.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
