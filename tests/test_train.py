"""Training, run directories, the runtime and the train/parse/gate/eval commands, on small real
models trained here on synthetic demonstrations (`lilac_robot.models.synthetic`) and the real encoder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lilac_robot.cli import main
from lilac_robot.data.dataset import EpisodeWriter
from lilac_robot.errors import UserInputError
from lilac_robot.models.runs import WEIGHTS_FILE, load_run
from lilac_robot.models.runtime import ImitationRuntime, LatentActionRuntime
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import Trainer, TrainConfig, train
from lilac_robot.robot.base import Observation
from lilac_robot.world.objects import TRACKED_OBJECTS

FAST = dict(epochs=20, hidden_dim=32, batch_size=64)


@pytest.fixture(scope="module")
def episodes():
    return synthetic_episodes(seed=0, per_task=5, per_correction=3, steps=20)


@pytest.fixture(scope="module")
def lilac_run(episodes, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "lilac"
    train(episodes, TrainConfig(model="lilac", **FAST), out, progress=False)
    return out


@pytest.fixture(scope="module")
def dataset_dir(episodes, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "synthetic"
    with EpisodeWriter(path, TRACKED_OBJECTS) as writer:
        for episode in episodes:
            writer.write(episode)
    return path


def _observation(rng: np.random.Generator) -> Observation:
    return Observation(
        0.0,
        rng.normal(size=7),
        np.zeros(7),
        rng.uniform(0.3, 0.6, 3),
        np.array([0.0, 1.0, 0.0, 0.0]),
        0.08,
        {name: rng.uniform(0.0, 0.5, 3) for name in TRACKED_OBJECTS},
    )


def test_training_lowers_held_out_error_and_writes_a_complete_run(lilac_run: Path) -> None:
    metrics = json.loads((lilac_run / "metrics.json").read_text())
    assert metrics["status"] == "complete" and metrics["validation"] == "held-out episodes"
    assert metrics["best_val_loss"] < 0.5 * metrics["initial_val_loss"]
    held_out = metrics["held_out"]
    assert held_out["controllability"] > 0.8 and held_out["scaling"] == 1.0
    assert held_out["reconstruction_mse"] == pytest.approx(metrics["best_val_loss"], rel=1e-4)
    for name in (
        "config.json",
        WEIGHTS_FILE,
        "normalization.json",
        "exemplars.json",
        "exemplar_embeddings.npy",
        "gate.json",
        "gate_learned.safetensors",
    ):
        assert (lilac_run / name).is_file(), name
    assert not list(lilac_run.glob("*.pkl")) and not list(lilac_run.glob("*.pt"))


def test_training_is_deterministic(episodes, tmp_path: Path) -> None:
    config = TrainConfig(model="lila", epochs=2, hidden_dim=16, seed=3)
    train(episodes, config, tmp_path / "a", progress=False)
    train(episodes, config, tmp_path / "b", progress=False)
    assert (tmp_path / "a" / WEIGHTS_FILE).read_bytes() == (tmp_path / "b" / WEIGHTS_FILE).read_bytes()


def test_ctrl_c_keeps_the_best_checkpoint(episodes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Fault injection: the validation pass raises KeyboardInterrupt at the 4th call, as Ctrl-C would.
    original = Trainer.validation_loss
    calls = {"n": 0}

    def interrupted(self: Trainer) -> float:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, "validation_loss", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(episodes, TrainConfig(model="lilac", epochs=50, hidden_dim=16), tmp_path / "run", progress=False)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["epochs_run"] == 2
    load_run(tmp_path / "run")  # intact and loadable (raises otherwise)
    best = min(h["val_loss"] for h in metrics["history"])
    assert metrics["best_val_loss"] == best


def test_runtime_basis_matches_the_reference_module_and_caches_corrections(lilac_run: Path) -> None:
    runtime = LatentActionRuntime.load(lilac_run)
    rng = np.random.default_rng(0)
    instruction = runtime.parse("put the banana in the basket")
    # An exemplar itself: with all-MiniLM-L6-v2, "move to the left" is closer to "move to the right" (0.88) than to most left phrasings.
    correction = runtime.parse(next(u for u, i in zip(runtime.index.utterances, runtime.index.intents) if i == "left"))
    assert instruction.accepted and instruction.alpha == 1.0 and instruction.intent == "pick-banana"
    assert correction.accepted and correction.alpha == 0.0 and correction.intent == "left"
    observation = _observation(rng)
    basis = runtime.basis(observation, instruction)
    language = torch.as_tensor(runtime.index.embeddings[runtime.index.row_of(instruction.exemplar)])[None]
    with torch.no_grad():
        reference = runtime.model.bases(torch.as_tensor(runtime.normalised_state(observation))[None], language, torch.ones(1))[0].numpy()
    np.testing.assert_allclose(basis, reference * runtime.action_scale, rtol=1e-4, atol=1e-7)
    z = np.array([0.3, -0.7])
    np.testing.assert_allclose(runtime.decode(observation, instruction, z), basis.T @ z, rtol=1e-5, atol=1e-9)
    assert np.array_equal(runtime.decode(observation, instruction, np.zeros(2)), np.zeros(6))
    fixed = runtime.basis(observation, correction)
    assert runtime.basis(_observation(rng), correction) is fixed  # state-independent, cached
    with pytest.raises(ValueError, match="accepted"):
        runtime.basis(observation, runtime.parse("what is the capital of France"))


def test_other_model_kinds_train_and_run(episodes, tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    train(episodes, TrainConfig(model="nolang", epochs=2, hidden_dim=16), tmp_path / "nolang", progress=False)
    nolang = LatentActionRuntime.load(tmp_path / "nolang")
    assert nolang.kind == "nolang" and nolang.basis(_observation(rng), None).shape == (2, 6)
    train(episodes, TrainConfig(model="imitation", action_space="joint-delta", epochs=2, hidden_dim=16), tmp_path / "bc", progress=False)
    imitation = ImitationRuntime.load(tmp_path / "bc")
    action, gripper = imitation.act(_observation(rng), imitation.parse("put the banana in the basket"))
    assert action.shape == (7,) and gripper in (0.0, 1.0)
    with pytest.raises(UserInputError, match="imitation model"):
        LatentActionRuntime.load(tmp_path / "bc")
    with pytest.raises(UserInputError, match="nolang model"):
        ImitationRuntime.load(tmp_path / "nolang")


def test_damaged_runs_are_one_sentence(lilac_run: Path, tmp_path: Path) -> None:
    import shutil

    from safetensors.torch import load_file, save_file

    broken = tmp_path / "broken"
    shutil.copytree(lilac_run, broken)
    state = load_file(str(broken / WEIGHTS_FILE))
    state["basis_head.2.weight"] = torch.zeros(3, 3)
    save_file(state, str(broken / WEIGHTS_FILE))
    with pytest.raises(UserInputError, match="shape"):
        load_run(broken)
    config = json.loads((broken / "config.json").read_text())
    (broken / "config.json").write_text(json.dumps({**config, "schema_version": 99}))
    with pytest.raises(UserInputError, match="schema version"):
        load_run(broken)
    with pytest.raises(UserInputError, match="not a run directory"):
        load_run(tmp_path)


def test_cli_train_parse_gate_eval(dataset_dir: Path, lilac_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli-run"
    assert (
        main(["train", "--model", "lila", "--data", str(dataset_dir), "--out", str(out), "--epochs", "2", "--hidden-dim", "16", "--quiet"])
        == 0
    )
    assert json.loads(capsys.readouterr().out)["status"] == "complete"
    assert main(["parse", "--run", str(lilac_run), "put the banana in the basket", ""]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines[0]["accepted"] and lines[0]["intent"] == "pick-banana" and not lines[1]["accepted"]
    assert set(lines[0]) >= {"utterance", "exemplar", "intent", "similarity", "accepted", "alpha", "gate"}
    assert main(["gate", "--run", str(lilac_run), "go left", "put the banana in the basket"]) == 0
    gates = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [g["alpha"] for g in gates] == [0.0, 1.0] and gates[0]["gate"] == "learned"
    assert main(["eval", "latent", "--run", str(lilac_run), "--data", str(dataset_dir)]) == 0
    assert 0.0 <= json.loads(capsys.readouterr().out)["controllability"] <= 1.0


def test_cli_bad_input_exits_two_and_writes_nothing(dataset_dir: Path, lilac_run: Path, tmp_path: Path, episodes) -> None:
    out = tmp_path / "never"
    assert main(["train", "--model", "lilac", "--data", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert main(["train", "--model", "lilac", "--data", str(dataset_dir), "--out", str(lilac_run)]) == 2  # exists
    assert main(["parse", "--run", str(dataset_dir), "hello"]) == 2  # not a run
    zero = synthetic_episodes(seed=1, per_task=1, per_correction=1, steps=5)
    for episode in zero:
        episode.actions_joint_delta[:] = 0.0
    with pytest.raises(UserInputError, match="joint-delta"):
        train(zero, TrainConfig(model="lilac", action_space="joint-delta"), out, progress=False)
    nan = synthetic_episodes(seed=1, per_task=1, per_correction=1, steps=5)
    nan[0].ee_position[2, 0] = np.nan
    with pytest.raises(UserInputError, match="NaN"):
        train(nan, TrainConfig(model="lilac"), out, progress=False)
    assert not out.exists()
