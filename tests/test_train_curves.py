"""TensorBoard curves of `lilac train`: the run folder's event files load in tensorboard's own
reader, and writing them leaves the trained weights bitwise unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from lilac_robot.cli import main
from lilac_robot.data.dataset import EpisodeWriter
from lilac_robot.models.runs import WEIGHTS_FILE
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.world.objects import TRACKED_OBJECTS

EPOCHS = 4


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "synthetic"
    with EpisodeWriter(path, TRACKED_OBJECTS) as writer:
        for episode in synthetic_episodes(seed=1, per_task=4, per_correction=3, steps=15):
            writer.write(episode)
    return path


def _train(dataset: Path, out: Path, *extra: str) -> None:
    code = main(
        [
            "train",
            "--model",
            "lilac",
            "--data",
            str(dataset),
            "--out",
            str(out),
            "--epochs",
            str(EPOCHS),
            "--hidden-dim",
            "16",
            "--batch-size",
            "64",
            "--quiet",
            *extra,
        ]
    )
    assert code == 0


def test_train_writes_event_files_that_tensorboard_reads(dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    _train(dataset, run)
    assert list(run.glob("events.out.tfevents.*")), "no event file in the run folder"
    events = EventAccumulator(str(run))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"loss/train", "loss/validation", "learning_rate", "held_out/controllability", "held_out/reconstruction_mse"} <= tags
    metrics = json.loads((run / "metrics.json").read_text())
    train_curve = events.Scalars("loss/train")
    assert [e.step for e in train_curve] == list(range(EPOCHS))
    for event, logged in zip(train_curve, metrics["history"], strict=True):
        assert event.value == pytest.approx(logged["train_loss"], rel=1e-6)
    rates = [e.value for e in events.Scalars("learning_rate")]
    assert rates[0] == pytest.approx(2e-3) and rates == sorted(rates, reverse=True) and rates[-1] < rates[0]  # cosine decay
    assert events.Scalars("held_out/controllability")[0].value == pytest.approx(metrics["held_out"]["controllability"], rel=1e-6)


def test_weights_are_bitwise_the_same_without_tensorboard(dataset: Path, tmp_path: Path) -> None:
    _train(dataset, tmp_path / "with")
    _train(dataset, tmp_path / "without", "--no-tensorboard")
    assert not list((tmp_path / "without").glob("events.out.tfevents.*"))
    assert (tmp_path / "with" / WEIGHTS_FILE).read_bytes() == (tmp_path / "without" / WEIGHTS_FILE).read_bytes()
