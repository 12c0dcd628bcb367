"""1,000 random strings through `parse` of a real (tiny) run: it never raises, every answer is a
stop, accepted with an exemplar and alpha, or rejected with a reason, and encodes as UTF-8 JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.intents import STOP_INTENT
from lilac_robot.models.runtime import LatentActionRuntime
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train

WORDS = ["move", "the", "banana", "left", "no", "up", "basket", "pour", "cup", "a", "bit", "links", "gauche", "左", "вверх", "🙂"]


def _random_string(rng: np.random.Generator) -> str:
    style = rng.integers(6)
    if style == 0:  # arbitrary code points, including controls and lone surrogates
        return "".join(
            chr(int(c)) for c in rng.integers(0, 0x10FFFF, rng.integers(0, 40)) if not 0xD800 <= c < 0xE000 or rng.random() < 0.5
        )
    if style == 1:  # word salad in several languages
        return " ".join(rng.choice(WORDS, rng.integers(1, 12)))
    if style == 2:  # whitespace and punctuation only
        return "".join(rng.choice(list(" \t\n\r.,!?-'\""), rng.integers(0, 20)))
    if style == 3:  # binary bytes decoded leniently
        return bytes(rng.integers(0, 256, rng.integers(1, 64), dtype=np.uint8)).decode("latin-1")
    if style == 4:  # very long
        return "move left " * int(rng.integers(50, 1100))
    return "".join(chr(int(c)) for c in rng.integers(32, 127, rng.integers(1, 80)))


@pytest.fixture(scope="module")
def runtime(tmp_path_factory) -> LatentActionRuntime:
    out: Path = tmp_path_factory.mktemp("fuzz") / "run"
    train(
        synthetic_episodes(seed=0, per_task=3, per_correction=2, steps=10),
        TrainConfig(model="lilac", epochs=1, hidden_dim=16),
        out,
        progress=False,
    )
    return LatentActionRuntime.load(out)


def test_a_thousand_random_strings_never_raise(runtime: LatentActionRuntime) -> None:
    rng = np.random.default_rng(2024)
    outcomes = {True: 0, False: 0}
    for _ in range(1000):
        text = _random_string(rng)
        result = runtime.parse(text)
        outcomes[result.accepted] += 1
        json.dumps(result.to_json(), ensure_ascii=False).encode("utf-8")  # no lone surrogate survives
        if result.intent == STOP_INTENT:
            assert result.accepted and result.exemplar is None and result.alpha is None
        elif result.accepted:
            assert result.exemplar in runtime.index.utterances and result.alpha in (0.0, 0.5, 1.0)
            assert result.similarity >= runtime.index.threshold
        else:
            assert result.reason and result.alpha is None
            assert len(result.closest) <= 3
    assert outcomes[False] > 0
    for text in ["", "   ", "x" * 10_000, "\x00\x01\x02\xff", "bewege den Arm bitte nach links", "把香蕉放进篮子里"]:
        assert runtime.parse(text).reason is not None or runtime.parse(text).accepted
