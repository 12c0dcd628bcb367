"""`lilac data info` and `lilac data plot` on a small hand-written dataset, and their bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from lilac_robot.data.dataset import EpisodeWriter
from lilac_robot.data.summary import summarize
from test_dataset import OBJECTS, make_episode


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", "data", *args], capture_output=True, text=True)


@pytest.fixture()
def small_dataset(tmp_path: Path) -> Path:
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        for seed, intent in enumerate(["left", "left", "up", "pick-banana"]):
            writer.write(make_episode(num_steps=8 + seed, seed=seed, intent=intent))
    return tmp_path / "ds"


def test_summary_counts_and_action_statistics(small_dataset: Path):
    from lilac_robot.data.dataset import read_episodes

    episodes = read_episodes(small_dataset)
    summary = summarize(episodes)
    assert summary["episodes"] == 4
    assert summary["by_intent"] == {"pick-banana": 1, "left": 2, "up": 1}
    assert summary["steps"] == {"total": 8 + 9 + 10 + 11, "min": 8, "mean": 9.5, "max": 11}
    assert summary["utterances"]["left"] == {"total": 8, "distinct": 2}  # make_episode says "left" phrasings
    rows = np.concatenate([e.actions_ee_delta for e in episodes])
    np.testing.assert_allclose(summary["actions"]["ee-delta"]["std"], rows.std(axis=0), atol=1e-6)


def test_info_prints_text_and_json(small_dataset: Path):
    text = _cli("info", str(small_dataset))
    assert text.returncode == 0, text.stderr
    assert "episodes: 4" in text.stdout and "left" in text.stdout
    info = json.loads(_cli("info", str(small_dataset), "--json").stdout)
    assert info["episodes"] == 4 and info["by_intent"]["left"] == 2


def test_plot_draws_a_png_with_one_colour_per_intent(small_dataset: Path, tmp_path: Path):
    out = tmp_path / "paths.png"
    result = _cli("plot", str(small_dataset), "--out", str(out))
    assert result.returncode == 0, result.stderr
    image = matplotlib.image.imread(out)[..., :3]
    # tab10's first three colours (pick-banana, left, up), drawn at alpha 0.8 over white, must appear.
    from matplotlib import colormaps

    for index in range(3):
        colour = 0.8 * np.array(colormaps["tab10"](index)[:3]) + 0.2
        assert (np.abs(image - colour).max(axis=2) < 0.05).sum() > 20, f"intent colour {index} is missing"


def test_bad_paths_exit_two_without_output(tmp_path: Path, small_dataset: Path):
    result = _cli("info", str(tmp_path / "nowhere"))
    assert result.returncode == 2 and "does not exist" in result.stderr
    result = _cli("plot", str(small_dataset), "--out", str(tmp_path / "paths.jpg"))
    assert result.returncode == 2 and "must end in .png" in result.stderr
    result = _cli("plot", str(small_dataset), "--out", str(tmp_path / "p.png"), "--intents", "tilt-cup")
    assert result.returncode == 2 and "no episodes" in result.stderr
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "paths.jpg").exists()


def test_a_reader_that_stops_reading_ends_the_command_quietly(small_dataset: Path):
    """`lilac data info D | head -1`: stdout closed before the command writes is not an error."""
    child = subprocess.Popen(
        [sys.executable, "-m", "lilac_robot.cli", "data", "info", str(small_dataset)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()  # before the child has started: its first write meets a closed pipe
    stderr = child.stderr.read().decode()
    assert child.wait(timeout=120) == 0, stderr
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr
