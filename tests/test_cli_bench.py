"""`lilac bench NAME --quick` runs each benchmark end to end and prints one JSON object (real
training, sessions, child processes and, for the console, headless Chromium). The figures are
timings on a shared machine, so only what they must be whatever the load is asserted here; the
targets are read in docs/benchmarks.md."""

from __future__ import annotations

import json

import pytest

from lilac_robot.cli import main
from lilac_robot.console.browser import CHROMIUM


def _bench(capsys: pytest.CaptureFixture[str], name: str) -> dict:
    assert main(["bench", name, "--quick"]) == 0
    out = capsys.readouterr().out
    return json.loads(out[out.index("{\n") :])  # viser prints its banner before the result


def test_models_trains_decodes_and_corrects(capsys: pytest.CaptureFixture[str]) -> None:
    result = _bench(capsys, "models")
    assert result["train_epochs"] == 20 and result["train_steps"] > 0
    assert result["decode_fast_vs_eager_max_abs_diff"] < 1e-5  # the numpy fast path is the torch module
    assert 0 < result["decode_p50_us"] <= result["decode_p99_us"]
    assert result["correction_utterances"] == 100 and result["correction_accepted_share"] > 0.5


def test_profile_attributes_an_episode_to_the_loops_parts(capsys: pytest.CaptureFixture[str]) -> None:
    result = _bench(capsys, "profile")
    parts = result["current"]["by_part_ms_per_episode"]
    assert result["repeats"] == 1 and result["mix"]["tasks"] == ["pick-banana"]
    assert parts["physics (mj_step)"] > 0 and parts["session loop"] > 0


@pytest.mark.xdist_group("browser")
@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium (scripts/setup.sh installs it)")
def test_console_teaches_and_shows_a_page_episode(capsys: pytest.CaptureFixture[str]) -> None:
    result = _bench(capsys, "console")
    assert result["teach_pick_to_use_ms"]["n"] == 3
    assert result["page_steps"] > 0 and result["page_observation_to_pixels_ms"]["n"] > 0
