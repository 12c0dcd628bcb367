"""Benchmarks that compare commits: their child scripts run against a checkout given by path, and a
folder that is no checkout is refused before anything runs."""

from __future__ import annotations

import argparse

import pytest

from lilac_robot.bench import eval as bench_eval
from lilac_robot.bench._children import checked_code_dir, run_child, this_code_dir
from lilac_robot.errors import UserInputError


def test_a_baseline_folder_without_the_package_is_refused(tmp_path):
    with pytest.raises(UserInputError, match="no lilac_robot package"):
        checked_code_dir(tmp_path)
    with pytest.raises(UserInputError, match="no lilac_robot package"):
        bench_eval.run(argparse.Namespace(quick=True, runs=None, episodes=None, workers=None, baseline=tmp_path))


def test_the_eval_child_runs_a_grid_with_the_given_code_and_digests_its_records():
    plan = {
        "methods": ["endeff"],
        "tasks": ["pick-banana"],
        "conditions": ["nominal"],
        "users": ["oracle"],
        "episodes": 1,
        "workers": 1,
        "run_dirs": {},
    }
    first, second = run_child("eval", this_code_dir(), plan), run_child("eval", this_code_dir(), plan)
    assert first["episodes"] == 1 and first["seconds"] > 0 and not first["interrupted"]
    assert first["episodes_sha256"] == second["episodes_sha256"]  # the same code gives the same records


def test_the_profile_child_attributes_the_episode_time_to_the_loop_parts():
    plan = {"methods": ["endeff"], "tasks": ["pick-banana"], "conditions": ["nominal"], "users": ["oracle"], "episodes": 1, "run_dirs": {}}
    result = run_child("profile", this_code_dir(), plan)
    parts = result["categories_cpu_s"]
    assert result["not_instrumented"] == []
    assert parts["physics (mj_step)"] > 0 and parts["IK"] > 0 and parts["user decisions: expert"] > 0
    assert abs(sum(parts.values()) - result["episode_cpu_s"]) < 1e-6  # exclusive times add up to the whole
    assert all(seconds >= 0 for seconds in parts.values())
