"""Aggregation into results.json, the Markdown report, records on disk, and the figures."""

import json

import numpy as np
import pytest
from matplotlib import image as mpimg

from lilac_robot.evaluation.aggregate import build_results, summarise
from lilac_robot.evaluation.figures import constant_runs, plot_method_bars, plot_trajectories
from lilac_robot.evaluation.records import EpisodeRecord, read_records
from lilac_robot.evaluation.report import render_report


def _record(method, task, success, seed=0, condition="nominal", jerk=10.0, time_s=5.0, corrections=0):
    path = np.column_stack([np.linspace(0.3, 0.5, 6), np.zeros(6), np.linspace(0.3, 0.1, 6)])
    active = np.array([False, False, True, True, False, False])
    return EpisodeRecord(
        method=method,
        task=task,
        condition=condition,
        user="oracle",
        seed=seed,
        success=success,
        failure_cause=None if success else "timeout",
        time_s=time_s,
        corrections=corrections,
        mode_switches=2 if method == "endeff" else 0,
        input_jerk=jerk,
        path_length_m=0.2,
        ee_path_base=path,
        correction_active=active,
        events=[(0.0, "said 'pick up the banana'")],
    )


def test_summary_of_hand_made_group():
    records = [
        _record("lilac", "pick-banana", True, time_s=4.0, jerk=10.0, corrections=1),
        _record("lilac", "pick-banana", True, seed=1, time_s=6.0, jerk=20.0, corrections=2),
        _record("lilac", "pick-banana", False, seed=2, time_s=60.0, jerk=30.0),
    ]
    summary = summarise(records)
    assert summary["successes"] == 2 and summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["time_s"] == pytest.approx(5.0)  # failures' 60 s excluded
    assert summary["corrections"] == pytest.approx(1.0)
    assert summary["input_jerk"] == pytest.approx(20.0)
    assert summary["input_jerk_sem"] == pytest.approx(10.0 / np.sqrt(3))
    assert summary["failures"] == {"timeout": 1}
    lower, upper = summary["success_ci"]
    assert lower < 2 / 3 < upper
    assert summarise([_record("lila", "pick-banana", False)])["time_s"] is None


def test_results_shape_with_one_and_several_conditions():
    records = [_record("lilac", "pick-banana", True), _record("lila", "pick-banana", False), _record("lilac", "pour-cereal", True)]
    single = build_results(records, {"users": "oracle"})
    assert set(single["methods"]) == {"lilac", "lila"}
    lilac = single["methods"]["lilac"]
    for key in ("success_rate", "success_ci", "input_jerk", "time_s", "corrections", "mode_switches"):
        assert key in lilac and key in lilac["tasks"]["pick-banana"]
    assert set(lilac["tasks"]) == {"pick-banana", "pour-cereal"}
    several = build_results(records + [_record("lilac", "pick-banana", False, condition="shifted")], {})
    assert "methods" not in several
    assert several["conditions"]["shifted"]["methods"]["lilac"]["success_rate"] == 0.0
    assert several["conditions"]["nominal"]["methods"]["lilac"]["success_rate"] == 1.0
    json.dumps(several)  # serialisable


def test_report_lists_every_condition_method_and_task():
    records = [
        _record("lilac", "pick-banana", True),
        _record("endeff", "pick-banana", False),
        _record("lilac", "pick-banana", True, condition="ambiguous"),
    ]
    text = render_report(build_results(records, {"users": "oracle"}), ["bars.png"])
    assert "## Condition: nominal" in text and "## Condition: ambiguous" in text
    assert "| lilac | 100% [" in text and "| endeff | 0% [" in text
    assert "timeout 1" in text and "![bars.png](bars.png)" in text


def test_records_round_trip_and_torn_last_line(tmp_path):
    records = [_record("lilac", "pick-banana", True), _record("lila", "pour-coffee", False, seed=3)]
    path = tmp_path / "episodes.jsonl"
    text = "".join(json.dumps(r.to_json()) + "\n" for r in records)
    path.write_text(text + text.splitlines()[0][:40])
    back = read_records(path)
    assert [(r.method, r.seed, r.success) for r in back] == [("lilac", 0, True), ("lila", 3, False)]
    np.testing.assert_allclose(back[0].ee_path_base, records[0].ee_path_base, atol=1e-4)
    assert back[0].correction_active.tolist() == records[0].correction_active.tolist()


def test_constant_runs_split():
    assert constant_runs(np.array([False, False, True, True, False])) == [(0, 2, False), (2, 4, True), (4, 5, False)]
    assert constant_runs(np.array([True])) == [(0, 1, True)]


def test_figures_are_written_as_nonblank_images(tmp_path):
    records = [_record("lilac", "pick-banana", True), _record("lila", "pick-banana", False), _record("lilac", "pour-cereal", True)]
    plot_trajectories(records, tmp_path / "trajectories.png")
    plot_method_bars(build_results(records, {})["methods"], tmp_path / "bars.png")
    for name in ("trajectories.png", "bars.png"):
        pixels = mpimg.imread(tmp_path / name)
        assert pixels.shape[0] > 100 and pixels.std() > 0.01  # something was drawn
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bars.png", "trajectories.png"]
