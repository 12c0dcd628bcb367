"""`lilac data merge`: episodes of several datasets in one, filtered by kind; clear errors, nothing half-written.

Real components: the dataset format (HDF5 episode files, manifests) and the CLI; the episodes are
the synthetic ones of `models.synthetic` (the merge never simulates).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lilac_robot.data.dataset import EpisodeWriter, read_episodes
from lilac_robot.data.merge import episode_kind
from lilac_robot.models.synthetic import synthetic_episodes


def _lilac(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", "data", *args], capture_output=True, text=True, timeout=300)


def _dataset(path: Path, seed: int, *, reversed_objects: bool = False, per_correction: int = 1) -> Path:
    episodes = synthetic_episodes(seed=seed, per_task=1, per_correction=per_correction, steps=8)
    if reversed_objects:
        episodes = [
            dataclasses.replace(e, object_names=e.object_names[::-1], object_positions=e.object_positions[:, ::-1]) for e in episodes
        ]
    with EpisodeWriter(path, episodes[0].object_names) as writer:
        for episode in episodes:
            writer.write(episode)
    return path


def test_merge_keeps_every_episode_of_a_source_and_only_the_asked_kinds_of_another(tmp_path: Path) -> None:
    first, second = _dataset(tmp_path / "a", 0), _dataset(tmp_path / "b", 1)
    done = _lilac("merge", str(first), f"{second}:correction", "--out", str(tmp_path / "m"), "--json")
    assert done.returncode == 0, done.stderr
    merged = read_episodes(tmp_path / "m")
    a, b = read_episodes(first), read_episodes(second)
    b_corrections = [e for e in b if episode_kind(e) == "correction"]
    assert 0 < len(b_corrections) < len(b)
    assert [(e.intent, e.ee_position.tobytes()) for e in merged] == [(e.intent, e.ee_position.tobytes()) for e in a + b_corrections]
    report = json.loads(done.stdout)
    assert report["episodes"] == len(merged) and [s["episodes"] for s in report["sources"]] == [len(a), len(b_corrections)]


def test_aggregated_rollouts_merge_by_default_and_by_their_kind(tmp_path: Path) -> None:
    episodes = synthetic_episodes(seed=3, per_task=1, per_correction=0, steps=8)
    rollout = dataclasses.replace(episodes[0], metadata={"kind": "aggregated", "labels": "expert"})
    with EpisodeWriter(tmp_path / "agg", rollout.object_names) as writer:
        writer.write(episodes[1])
        writer.write(rollout)
    everything = _lilac("merge", str(tmp_path / "agg"), "--out", str(tmp_path / "all"))
    only = _lilac("merge", f"{tmp_path / 'agg'}:aggregated", "--out", str(tmp_path / "only"))
    assert everything.returncode == 0 and only.returncode == 0, everything.stderr + only.stderr
    assert [episode_kind(e) for e in read_episodes(tmp_path / "all")] == ["task", "aggregated"]
    assert [episode_kind(e) for e in read_episodes(tmp_path / "only")] == ["aggregated"]


@pytest.mark.parametrize(
    "case, message",
    [
        ("objects", "tracks objects"),
        ("missing", "has no dataset.json"),
        ("kind", "hold no episode of the kinds"),
        ("exists", "already exists"),
    ],
)
def test_a_merge_that_cannot_be_done_is_one_sentence_and_writes_nothing(tmp_path: Path, case: str, message: str) -> None:
    first = _dataset(tmp_path / "a", 0)
    sources = {
        "objects": [str(first), str(_dataset(tmp_path / "reversed", 1, reversed_objects=True))],
        "missing": [str(first), str(tmp_path / "nothing-here")],
        "kind": [f"{_dataset(tmp_path / 'tasks', 1, per_correction=0)}:correction"],
        "exists": [str(first)],
    }[case]
    out = tmp_path / "m"
    if case == "exists":
        out.mkdir()
        (out / "mine.txt").write_text("not lilac's")
    done = _lilac("merge", *sources, "--out", str(out))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    if case == "exists":
        assert [p.name for p in out.iterdir()] == ["mine.txt"]
    else:
        assert not out.exists()
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left behind
