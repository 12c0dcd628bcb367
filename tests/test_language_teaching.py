"""Teaching a run's exemplar index a phrase (`language.teaching`): on a small real run trained here
on synthetic demonstrations, with the real sentence encoder and real files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.cli import main
from lilac_robot.errors import UserInputError
from lilac_robot.language.teaching import CURRENT_FILE, TAUGHT_DIR, IndexVersions, TeachingRefused
from lilac_robot.models.runs import load_run
from lilac_robot.models.runtime import LatentActionRuntime
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train

PHRASE = "could you scoot it leftwards a smidge"


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "lilac"
    train(
        synthetic_episodes(0, per_task=2, per_correction=2, steps=20),
        TrainConfig(model="lilac", epochs=3, hidden_dim=32),
        out,
        progress=False,
    )
    return out


@pytest.fixture
def run(trained_run: Path, tmp_path: Path) -> Path:
    """A fresh copy of the trained run for each test (teaching writes into it)."""
    copy = tmp_path / "run"
    shutil.copytree(trained_run, copy)
    return copy


def test_a_rejected_phrase_taught_is_accepted_next_time_saved_and_read_by_parse(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runtime = LatentActionRuntime.load(run)
    before = runtime.parse(PHRASE)
    assert not before.accepted and before.similarity < runtime.index.threshold
    classifier_before = runtime.index.classifier
    change = runtime.teach(PHRASE, "left")
    assert not runtime.parse(PHRASE).accepted  # saved, but not in force until use_index
    runtime.use_index(change)
    after = runtime.parse(PHRASE)
    assert after.accepted and after.intent == "left" and after.taught == PHRASE
    assert after.similarity == pytest.approx(1.0, abs=1e-5)
    # The model is conditioned on a training exemplar of the intent, never the taught embedding.
    assert after.exemplar == change.stands_for and after.exemplar in runtime.index.utterances[: runtime.index.training_size]
    assert runtime.index.intents[runtime.index.row_of(after.exemplar)] == "left"
    assert after.alpha == runtime.parse(after.exemplar).alpha == 0.0
    assert not np.array_equal(runtime.index.classifier.weights, classifier_before.weights)  # refitted
    assert runtime.index.size == runtime.index.training_size + 1
    # On disk: version 1 is current; a new load, and `lilac parse`, read it.
    versions = IndexVersions(run)
    assert versions.current == 1 and versions.versions() == [1] and change.version == 1
    reloaded = load_run(run)
    assert reloaded.index_version == 1 and reloaded.index.stands_for == {PHRASE: change.stands_for}
    assert main(["parse", "--run", str(run), PHRASE]) == 0
    parsed = json.loads(capsys.readouterr().out)
    assert parsed["accepted"] and parsed["taught"] == PHRASE and parsed["intent"] == "left"


def test_undo_restores_the_previous_version_and_keeps_every_saved_one(run: Path) -> None:
    runtime = LatentActionRuntime.load(run)
    runtime.use_index(runtime.teach(PHRASE, "left"))
    second = f"{PHRASE} right now"
    runtime.use_index(runtime.teach(second, "left"))
    assert runtime.index_version == 2 and runtime.parse(second).accepted
    undo = runtime.undo_teaching()
    assert undo.version == 1 and undo.action == "undo"
    runtime.use_index(undo)
    assert runtime.parse(PHRASE).accepted and runtime.parse(second).taught != second
    runtime.use_index(runtime.undo_teaching())
    assert runtime.index_version == 0 and not runtime.parse(PHRASE).accepted
    assert runtime.index.size == runtime.index.training_size
    with pytest.raises(TeachingRefused, match="nothing to undo"):
        runtime.undo_teaching()
    versions = IndexVersions(run)
    assert versions.current == 0 and versions.versions() == [1, 2]
    # Every version a log may name loads again, without moving what is current.
    assert runtime.saved_index(2).stands_for.keys() == {PHRASE, second}
    assert versions.current == 0
    # Teaching after an undo branches from the version in force.
    runtime.use_index(runtime.teach(second, "left"))
    assert runtime.index_version == 3 and versions.parent_of(3) == 0 and runtime.index.stands_for.keys() == {second}


def test_a_taught_phrase_never_overrides_a_stop_or_a_negation(run: Path) -> None:
    runtime = LatentActionRuntime.load(run)
    runtime.use_index(runtime.teach(PHRASE, "left"))
    assert runtime.parse(f"{PHRASE}, no wait, stop").intent == "stop"
    assert runtime.parse(f"stop {PHRASE}").intent == "stop"
    negated = runtime.parse(f"don't {PHRASE}")
    assert not negated.accepted and negated.taught is None
    for utterance, intent, reason in [
        ("please halt right there", "left", "reads as a stop"),
        ("don't go left", "left", "where not to go"),
        ("go right a bit", "left", "'right'"),
        ("bump it left", "forward", "'left'"),
        (PHRASE, "stop", "cannot teach a stop"),
        ("take it a little higher", "no-such-intent", "no training utterance"),
    ]:
        with pytest.raises(TeachingRefused, match=reason):
            runtime.teach(utterance, intent)
    trained = runtime.index.utterances[0]
    with pytest.raises(TeachingRefused, match="already a training utterance"):
        runtime.teach(trained, runtime.index.intents[0])
    assert IndexVersions(run).versions() == [1]  # nothing refused was saved


def test_reteaching_keeps_one_row_and_a_correction_must_name_its_direction(run: Path) -> None:
    runtime = LatentActionRuntime.load(run)
    with pytest.raises(TeachingRefused, match="names no direction"):
        runtime.teach("nudge it a touch", "left")
    phrase = "nudge it a touch to the left"
    runtime.use_index(runtime.teach(phrase, "left"))
    runtime.use_index(runtime.teach(phrase, "left"))
    assert runtime.index.utterances.count(phrase) == 1 and runtime.index_version == 2
    assert runtime.parse(phrase).taught == phrase


def test_a_failed_save_changes_nothing_and_damage_is_one_sentence(run: Path) -> None:
    runtime = LatentActionRuntime.load(run)
    blocker = run / TAUGHT_DIR / "v0001.safetensors"
    blocker.mkdir(parents=True)  # a folder where the version file goes: the save is refused
    with pytest.raises(UserInputError, match="is a folder"):
        runtime.teach(PHRASE, "left")
    assert IndexVersions(run).current == 0 and runtime.index_version == 0 and not runtime.parse(PHRASE).accepted
    assert sorted(p.name for p in (run / TAUGHT_DIR).iterdir()) == ["v0001.safetensors"]  # no temporary file left
    blocker.rmdir()
    runtime.use_index(runtime.teach(PHRASE, "left"))
    (run / TAUGHT_DIR / CURRENT_FILE).write_text("{not json")
    with pytest.raises(UserInputError, match="damaged"):
        load_run(run)
    (run / TAUGHT_DIR / CURRENT_FILE).write_text('{"version": 7}')
    with pytest.raises(UserInputError, match="version 7"):
        load_run(run)
    (run / TAUGHT_DIR / CURRENT_FILE).write_text('{"version": 1}')
    exemplars = run / "exemplars.json"
    exemplars.write_text(exemplars.read_text().replace('"threshold"', '"threshold" ', 1))  # as if retrained
    with pytest.raises(UserInputError, match="retrained"):
        load_run(run)
