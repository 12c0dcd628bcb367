"""SIGKILL at a (seeded) random point of `generate`, `train`, `import-lila` and `eval`, real
processes throughout (issue 11, items 4 and 8): afterwards no half output loads, no finished output
is lost, the next start cleans what the killed one left, and `generate --resume` completes the
dataset exactly as an uninterrupted run writes it."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from lilac_robot.data.dataset import episode_files, is_complete, read_episodes, read_manifest
from lilac_robot.data.generate import resume_dataset
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory
from lilac_robot.models.runs import load_run, read_config
from lilac_robot.models.training import TrainConfig, train
from test_dataset import assert_same

pytestmark = pytest.mark.xdist_group("faults-kills")  # one worker at a time: the other core stays free for the killed processes


def _lilac(*args: str) -> subprocess.Popen[str]:
    """`lilac ARGS` in its own process group (so a kill takes its worker processes too)."""
    return subprocess.Popen(
        [sys.executable, "-m", "lilac_robot.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _kill_when(process: subprocess.Popen[str], ready: Callable[[], bool], extra_delay_s: float, timeout_s: float = 120) -> bool:
    """SIGKILL the process group `extra_delay_s` after `ready()` first holds; False if it finished first."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        if process.poll() is not None:
            return False
        assert time.monotonic() < deadline, "the command never reached the kill point"
        time.sleep(0.01)
    time.sleep(extra_delay_s)
    finished = process.poll() is not None
    if not finished:
        os.killpg(process.pid, signal.SIGKILL)
    process.communicate(timeout=60)
    return not finished


def _staging(parent: Path, name: str) -> list[Path]:
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.") and p.name.endswith(".tmp")]


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_killed_generate_keeps_its_episodes_says_incomplete_and_resume_completes_it(tmp_path: Path):
    plan = [
        "--tasks",
        "pick-banana",
        "--demos-per-task",
        "2",
        "--corrections-per-intent",
        "2",
        "--utterances-per-episode",
        "2",
        "--seed",
        "3",
    ]
    reference = _lilac("data", "generate", *plan, "--workers", "1", "--out", str(tmp_path / "reference"))
    killed_out = tmp_path / "killed"
    rng = random.Random(11)
    kill_after_episodes = rng.randint(1, 6)
    killed = _lilac("data", "generate", *plan, "--workers", "1", "--out", str(killed_out))
    assert _kill_when(killed, lambda: len(episode_files(killed_out)) >= kill_after_episodes, rng.uniform(0.0, 0.3))
    _, stderr = reference.communicate(timeout=180)
    assert reference.returncode == 0, stderr
    expected = read_episodes(tmp_path / "reference")

    survivors = read_episodes(killed_out)  # every file there loads: none is half-written
    assert 1 <= len(survivors) < len(expected)
    for survivor, original in zip(survivors, expected, strict=False):
        assert_same(survivor, original)
    assert not is_complete(read_manifest(killed_out))
    info = subprocess.run(
        [sys.executable, "-m", "lilac_robot.cli", "data", "info", "--json", str(killed_out)], capture_output=True, text=True
    )
    assert info.returncode == 0 and '"complete": false' in info.stdout

    resumed = subprocess.run(
        [sys.executable, "-m", "lilac_robot.cli", "data", "generate", "--resume", "--workers", "1", "--out", str(killed_out)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert resumed.returncode == 0, resumed.stderr
    completed = read_episodes(killed_out)
    assert len(completed) == len(expected)
    for episode, original in zip(completed, expected, strict=True):
        assert_same(episode, original)
    assert is_complete(read_manifest(killed_out))
    assert not [p for p in killed_out.rglob(".*.tmp")], "the killed writer's temporary files are cleaned"
    assert resume_dataset(killed_out, progress=False)["already_complete"]


def test_killed_train_never_leaves_a_run_and_never_costs_the_one_it_replaces(synthetic_dataset: Path, tmp_path: Path):
    dataset = synthetic_dataset
    runs = tmp_path / "runs"
    train(read_episodes(dataset), TrainConfig(model="lilac", epochs=1, hidden_dim=16), runs / "lilac", progress=False)
    before = _files(runs / "lilac")
    rng = random.Random(5)
    process = _lilac(
        "train",
        "--model",
        "lilac",
        "--data",
        str(dataset),
        "--out",
        str(runs / "lilac"),
        "--force",
        "--epochs",
        "100000",
        "--hidden-dim",
        "16",
        "--quiet",
    )
    in_training = lambda: any((staging / "metrics.json").exists() for staging in _staging(runs, "lilac"))  # noqa: E731
    assert _kill_when(process, in_training, rng.uniform(0.0, 1.0))  # in the first epochs
    assert _files(runs / "lilac") == before, "the run --force would have replaced is intact, and no other run appeared"
    load_run(runs / "lilac")
    assert _staging(runs, "lilac"), "the killed run stays hidden in its staging folder"
    with pytest.raises(UserInputError, match="unfinished output"):
        load_run(_staging(runs, "lilac")[0])  # ... where it does not load, even when named
    with pytest.raises(UserInputError, match="unfinished output"):
        read_config(_staging(runs, "lilac")[0])  # nor does its config, which eval reads to name a run's kind
    with atomic_directory(runs / "next", "run"):  # the next start in that folder
        pass
    assert sorted(p.name for p in runs.iterdir()) == ["lilac", "next"]


def test_killed_import_lila_leaves_nothing_that_loads_and_the_next_import_cleans_up(lila_dir: Path, tmp_path: Path):
    rng = random.Random(7)
    out = tmp_path / "lila"
    process = _lilac("data", "import-lila", str(lila_dir), "--out", str(out))
    killed = _kill_when(process, lambda: bool(_staging(tmp_path, "lila")), rng.uniform(0.0, 2.0))
    if killed:
        assert not out.exists()
        assert _staging(tmp_path, "lila")
        with pytest.raises(UserInputError, match="unfinished output"):
            read_manifest(_staging(tmp_path, "lila")[0])
        info = subprocess.run(
            [sys.executable, "-m", "lilac_robot.cli", "data", "info", str(_staging(tmp_path, "lila")[0])], capture_output=True, text=True
        )
        assert info.returncode == 2 and "unfinished output" in info.stderr, info.stderr
    else:
        assert len(read_episodes(out)) == 225  # it finished first: a whole dataset
    second = subprocess.run(
        [sys.executable, "-m", "lilac_robot.cli", "data", "import-lila", str(lila_dir), "--out", str(tmp_path / "again")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert second.returncode == 0, second.stderr
    assert not _staging(tmp_path, "lila"), "the killed import's staging folder is gone"
    assert len(read_episodes(tmp_path / "again")) == 225


def test_killed_eval_writes_no_results_folder(tmp_path: Path):
    rng = random.Random(3)
    out = tmp_path / "results"
    process = _lilac(
        "eval",
        "--methods",
        "endeff",
        "--tasks",
        "pick-banana",
        "--condition",
        "nominal",
        "--episodes",
        "4",
        "--workers",
        "2",
        "--out",
        str(out),
    )
    assert _kill_when(process, lambda: bool(_staging(tmp_path, "results")), rng.uniform(0.5, 3.0))
    assert not out.exists()
    leftover = _staging(tmp_path, "results")
    assert leftover and not (leftover[0] / "results.json").exists()
    with atomic_directory(tmp_path / "next", "evaluation"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["next"]
