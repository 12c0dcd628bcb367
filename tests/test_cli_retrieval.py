"""`lilac retrieval`: the four ways of reading an utterance measured on the evaluation vocabulary
(real sentence encoder, packaged phrasings and vocabulary)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lilac_robot.cli import main
from lilac_robot.cli.retrieval import CONFIGURATIONS
from lilac_robot.users.vocabulary import load_vocabulary


def test_retrieval_reports_every_configuration_and_what_runs_use_confuses_no_opposites(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["retrieval"]) == 0
    report = json.loads(capsys.readouterr().out)
    sentences = sum(len(v) for v in load_vocabulary().phrasings.values())
    assert list(report["configurations"]) == [name for name, _, _ in CONFIGURATIONS]
    assert all(figures["utterances"] == sentences for figures in report["configurations"].values())
    in_use = report["configurations"]["classifier+lexical"]
    assert in_use["opposite_accepted"] == 0 and in_use["intent_accuracy_accepted"] >= 0.95
    assert report["configurations"]["nearest"]["opposite_accepted"] > 0  # what the classifier is there for


def test_retrieval_refuses_a_missing_vocabulary_in_one_sentence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["retrieval", "--vocab", str(tmp_path / "none.json")]) == 2
    assert "none.json" in capsys.readouterr().err
