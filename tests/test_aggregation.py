"""Data aggregation (`aggregation`, `lilac data aggregate`) with real components: MuJoCo rollouts of a
real (tiny) trained run behind the safety filter, the scripted expert as takeover and labeller, the
real dataset writer and `lilac train`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.aggregation.rollout import AggregationRunner
from lilac_robot.aggregation.rounds import AggregationPlan, aggregate_dataset
from lilac_robot.data.annotations import load_phrasings
from lilac_robot.data.dataset import read_episodes, read_manifest
from lilac_robot.data.expert import V_MAX, W_MAX
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.models.samples import supervised_steps
from lilac_robot.users.vocabulary import Vocabulary

LILAC = [sys.executable, "-m", "lilac_robot.cli"]
PLAN = AggregationPlan(rounds=2, rollouts_per_task=1, users=("oracle",), tasks=("pick-banana",), seed=5)


def _aggregate_command(dataset: Path, run: Path, out: Path, *extra: str) -> list[str]:
    """`lilac data aggregate --data dataset --run run --out out *extra` as a subprocess command."""
    return [*LILAC, "data", "aggregate", "--data", str(dataset), "--run", str(run), "--out", str(out), *extra]


def _runner(run: Path) -> AggregationRunner:
    phrasings = load_phrasings()
    return AggregationRunner(run, "lilac", Vocabulary({k: tuple(v) for k, v in phrasings.items()}, {}), phrasings, 10.0)


def test_a_rollout_labels_every_visited_state_with_the_experts_command(synthetic_run: Path) -> None:
    """An untrained model stalls at once, so the expert takes over again and again and finishes the
    task; where the expert drove, the arm did what the label says it commanded."""
    rollout = _runner(synthetic_run).run_labelled(EpisodeSpec("lila", "pick-banana", "nominal", "oracle", 0, 17))
    episode = rollout.episode
    assert rollout.record.success and rollout.takeovers >= 1 and not rollout.unaided_success
    assert episode.labels == "expert" and episode.intervened.any() and not episode.intervened.all()
    assert episode.num_steps == round(rollout.record.time_s * 10)
    # the expert's speeds (its deliberate last-millimetre alignment may add a little to V_MAX)
    assert np.linalg.norm(episode.actions_ee_delta[:, :3], axis=1).max() <= 1.01 * V_MAX * 0.1
    assert np.linalg.norm(episode.actions_ee_delta[:, 3:], axis=1).max() <= W_MAX * 0.1 + 1e-9
    driven = np.flatnonzero(episode.intervened[:-1])
    achieved = np.diff(episode.ee_position, axis=0)[driven]
    np.testing.assert_allclose(achieved, episode.actions_ee_delta[driven, :3], atol=0.004)
    assert supervised_steps(episode).all()


def test_rounds_add_labelled_rollouts_to_the_input_and_report_each_round(
    synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path
) -> None:
    summary = aggregate_dataset(synthetic_dataset, synthetic_run, PLAN, tmp_path / "agg", workers=1, progress=False)
    original, aggregated = read_episodes(synthetic_dataset), read_episodes(tmp_path / "agg")
    assert len(aggregated) == len(original) + 2 == summary["episodes"] and summary["aggregated"] == 2
    for before, after in zip(original, aggregated):
        np.testing.assert_array_equal(before.actions_ee_delta, after.actions_ee_delta)
    added = aggregated[len(original) :]
    assert all(e.labels == "expert" and e.intent == "pick-banana" and e.utterances for e in added)
    rounds = read_manifest(tmp_path / "agg")["aggregation"]["rounds"]
    assert [r["round"] for r in rounds] == [1, 2] and rounds == summary["rounds"]
    assert rounds[0]["train_s"] == 0.0 and rounds[1]["train_s"] > 0.0  # round 2 rolled out a model retrained on round 1's data
    assert all(r["relabelled_steps"] > 0 and r["rollouts"] == 1 for r in rounds)
    assert not any(p.name.startswith(".") and p.is_dir() for p in (tmp_path / "agg").iterdir())  # the round runs are gone


def test_the_aggregated_data_does_not_depend_on_the_number_of_workers(synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path) -> None:
    plan = AggregationPlan(rounds=1, rollouts_per_task=2, users=("oracle", "population"), tasks=("pick-banana",), seed=1)
    for workers in (1, 2):
        aggregate_dataset(synthetic_dataset, synthetic_run, plan, tmp_path / f"w{workers}", workers=workers, progress=False)
    one, two = read_episodes(tmp_path / "w1"), read_episodes(tmp_path / "w2")
    assert len(one) == len(two)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.ee_position, b.ee_position)
        np.testing.assert_array_equal(a.actions_ee_delta, b.actions_ee_delta)


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--rounds", "0"], "--rounds"),
        (["--rollouts", "0"], "--rollouts"),
        (["--users", "experts"], "user group"),
        (["--condition", "ambiguous"], "scene condition"),
    ],
)
def test_bad_plans_are_refused_before_anything_is_written(
    synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path, extra: list[str], says: str
) -> None:
    result = subprocess.run(
        _aggregate_command(synthetic_dataset, synthetic_run, tmp_path / "agg", *extra), capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2 and says in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "agg").exists() and list(tmp_path.iterdir()) == []


def test_an_output_inside_the_input_dataset_is_refused(synthetic_dataset: Path, synthetic_run: Path) -> None:
    result = subprocess.run(
        _aggregate_command(synthetic_dataset, synthetic_run, synthetic_dataset / "more"), capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2 and "inside" in result.stderr
    assert not (synthetic_dataset / "more").exists()


def test_a_killed_aggregation_leaves_nothing_that_loads(synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "agg"
    command = _aggregate_command(
        synthetic_dataset, synthetic_run, out, "--rounds", "2", "--rollouts", "3", "--tasks", "pick-banana", "--workers", "1"
    )
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(tmp_path.glob(".agg.*/episodes/*.hdf5")):
        time.sleep(0.2)
    assert any(tmp_path.glob(".agg.*/episodes/*.hdf5")), "the aggregation never started writing"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)
    assert not out.exists()
    result = subprocess.run([*LILAC, "data", "info", str(out), "--json"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    finished = subprocess.run(
        _aggregate_command(synthetic_dataset, synthetic_run, out, "--rounds", "1", "--rollouts", "1", "--tasks", "pick-banana", "--json"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert finished.returncode == 0, finished.stderr
    assert json.loads(finished.stdout)["aggregated"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agg"]  # the killed run's staging folder was cleaned away
