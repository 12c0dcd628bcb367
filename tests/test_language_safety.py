"""Language that must not move the arm, through the whole parser of a real trained run (the real
sentence encoder, exemplar index, intent classifier and gate): stops, negations, self-repairs,
contradictions and bags of domain words; that every packaged phrasing the encoder accepts with its
intent is still accepted; and `lilac parse` in a real process printing UTF-8 JSON for any bytes.

The baseline is the same run's parser with the lexical rules off (`lexical=False`: encoder, index
and threshold only), which accepts everything the parser before these rules accepted.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.cli import main
from lilac_robot.data.annotations import load_phrasings
from lilac_robot.intents import STOP_INTENT
from lilac_robot.language.parser import UtteranceParser
from lilac_robot.models.runtime import LatentActionRuntime
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.users.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("language-safety") / "lilac"
    train(
        synthetic_episodes(seed=0, per_task=5, per_correction=3, steps=20),
        TrainConfig(model="lilac", epochs=1, hidden_dim=16),
        out,
        progress=False,
    )
    return out


@pytest.fixture(scope="module")
def runtime(run_dir: Path) -> LatentActionRuntime:
    return LatentActionRuntime.load(run_dir)


@pytest.fixture(scope="module")
def baseline(runtime: LatentActionRuntime) -> UtteranceParser:
    return UtteranceParser(runtime.index, runtime.gate, runtime.parser.encoder, lexical=False)


def _phrasings() -> dict[str, dict[str, tuple[str, ...]]]:
    vocabulary = load_vocabulary()
    annotations = {intent: tuple(texts) for intent, texts in load_phrasings().items()}
    return {"annotations": annotations, "vocabulary": vocabulary.phrasings, "ambiguous": vocabulary.ambiguous}


def test_every_phrasing_the_encoder_accepts_as_its_intent_is_still_accepted(runtime, baseline) -> None:
    table = {}
    for source, phrasings in _phrasings().items():
        kept = before = after = 0
        for intent, texts in phrasings.items():
            for text in texts:
                old, new = baseline.parse(text), runtime.parse(text)
                if old.accepted and old.intent == intent:
                    before += 1
                    assert new.accepted and new.intent == intent, (source, text, new.reason)
                    kept += 1
                after += new.accepted and new.intent == intent
        table[source] = (before, after)
        assert kept == before
    assert table["annotations"][0] > 150 and table["vocabulary"][0] > 80  # the run understands most of them at all


def test_stops_are_stops_whatever_the_encoder_thinks(runtime, baseline) -> None:
    for text in ["stop", "STOP!", "halt", "Freeze.", "hold still", "don't move", "emergency stop", "stop moving", "e-stop now"]:
        result = runtime.parse(text)
        assert result.intent == STOP_INTENT and result.accepted and result.alpha is None and result.exemplar is None, text
        assert result.to_json()["intent"] == "stop"
    assert baseline.parse("stop moving").intent != STOP_INTENT  # the encoder alone took it for a motion


def test_negations_repairs_and_contradictions_through_the_parser(runtime, baseline) -> None:
    for text, direction in [("not left", "left"), ("do not go up", "up"), ("never go down", "down"), ("don't go up", "up"),
                            ("never go forward", "forward"), ("please don't lower it", "down"), ("do not move it down", "down")]:  # fmt: skip
        result = runtime.parse(text)
        assert not (result.accepted and result.intent == direction) and result.reason, text
    assert baseline.parse("not left").intent == "left"  # what the encoder alone makes of it
    for text, intent in [("left, no wait, right", "right"), ("to the right, I mean left", "left"), ("up -- sorry, down", "down"),
                         ("no, to the left", "left"), ("no no, more left", "left")]:  # fmt: skip
        result = runtime.parse(text)
        assert result.accepted and result.intent == intent, (text, result.reason)
    for text in ["left right up down", "up down up down"]:
        assert not runtime.parse(text).accepted


def _bags(words: list[str], count: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    return [" ".join(rng.choice(words, int(rng.integers(2, 8)))) for _ in range(count)]


def test_bags_of_domain_words_are_mostly_refused(runtime, baseline) -> None:
    """Random bags of 2-7 words drawn from every packaged phrasing (seeded): the share that moves
    the arm (accepted, not a stop) before and after the rules."""
    words = sorted(
        {w for table in _phrasings().values() for texts in table.values() for t in texts for w in re.findall(r"[a-z']+", t.lower())}
    )
    bags = _bags(words, 200, seed=11)
    moves = lambda parser: np.mean([(r := parser.parse(bag)).accepted and r.intent != STOP_INTENT for bag in bags])  # noqa: E731
    before, after = moves(baseline), moves(runtime)
    print(f"bags of domain words that move the arm: {before:.2f} before, {after:.2f} after")
    assert before > 0.45  # the encoder alone accepts most bags
    assert after < 0.3 and after < 0.5 * before


def test_lilac_parse_prints_utf8_json_for_any_bytes(run_dir: Path) -> None:
    env = {**os.environ, "PYTHONIOENCODING": "latin-1"}  # a terminal that cannot show most of Unicode
    arguments = [b"stop", b"go le\xff\xfeft", "go \u202eleft\u202c 左".encode(), b"\x80\x81\x82\x83", b"not left"]
    result = subprocess.run(
        [sys.executable, "-m", "lilac_robot.cli", "parse", "--run", str(run_dir), *arguments], capture_output=True, env=env, timeout=300
    )
    assert result.returncode == 0, result.stderr.decode("utf-8", "replace")
    lines = [json.loads(line) for line in result.stdout.decode("utf-8").splitlines()]  # strict UTF-8
    assert [line["intent"] for line in lines][:1] == ["stop"] and lines[0]["accepted"]
    assert lines[1]["utterance"] == "go left" and lines[2]["utterance"] == "go left 左"
    assert not lines[3]["accepted"] and "binary" in lines[3]["reason"]
    assert not lines[4]["accepted"]


def test_lilac_parse_reads_any_bytes_on_standard_input(run_dir: Path, monkeypatch, capsysbinary) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(b"halt!\nno, to the le\xfeft\r\n"), encoding="utf-8", errors="strict"))
    assert main(["parse", "--run", str(run_dir)]) == 0
    first, second = (json.loads(line) for line in capsysbinary.readouterr().out.decode("utf-8").splitlines())
    assert first["intent"] == "stop" and second["utterance"] == "no, to the left" and second["intent"] == "left"
