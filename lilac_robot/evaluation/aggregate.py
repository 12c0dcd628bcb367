# Exercised by tests/test_evaluation_report.py
"""Aggregate episode records into the documented `results.json` structure.

Shape (every summary has the same keys; see `summarise`):

    {
      "schema_version": 1,
      "settings": {...how the evaluation was run...},
      "conditions": {
        "<condition>": {"methods": {"<method>": {<summary>, "tasks": {"<task id>": {<summary>}}}}}
      },
      "methods": {...}          # only when exactly one condition ran: that condition's methods
    }

Summary keys:
    n_episodes, successes, success_rate (k / n), success_ci ([lower, upper], 95 % Wilson),
    time_s (mean simulated seconds to completion over the *successful* episodes; null if none),
    corrections and mode_switches (mean per episode), input_jerk (mean per episode, deflection /
    s^3) with input_jerk_sem (its standard error), path_length_m (mean per episode, metres),
    failures ({cause: episodes}).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lilac_robot.evaluation.metrics import failures_by_cause, mean_or_none, wilson_interval
from lilac_robot.evaluation.records import EpisodeRecord

RESULTS_SCHEMA_VERSION = 1


def summarise(records: Sequence[EpisodeRecord]) -> dict:
    """The summary of a group of episodes (keys in the module docstring)."""
    n = len(records)
    successes = sum(1 for r in records if r.success)
    lower, upper = wilson_interval(successes, n)
    jerks = np.array([r.input_jerk for r in records], dtype=float)
    jerk_sem = float(jerks.std(ddof=1) / np.sqrt(n)) if n > 1 else None
    return {
        "n_episodes": n,
        "successes": successes,
        "success_rate": successes / n if n else None,
        "success_ci": [lower, upper],
        "time_s": mean_or_none(r.time_s for r in records if r.success),
        "corrections": mean_or_none(r.corrections for r in records),
        "mode_switches": mean_or_none(r.mode_switches for r in records),
        "input_jerk": mean_or_none(jerks),
        "input_jerk_sem": jerk_sem,
        "path_length_m": mean_or_none(r.path_length_m for r in records),
        "failures": failures_by_cause(None if r.success else (r.failure_cause or "unknown") for r in records),
    }


def _ordered_unique(values: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(values))


def summarise_methods(records: Sequence[EpisodeRecord]) -> dict:
    """{method: summary + {"tasks": {task: summary}}} for records of one condition, in first-seen order."""
    methods: dict[str, dict] = {}
    for method in _ordered_unique([r.method for r in records]):
        of_method = [r for r in records if r.method == method]
        summary = summarise(of_method)
        summary["tasks"] = {
            task: summarise([r for r in of_method if r.task == task]) for task in _ordered_unique([r.task for r in of_method])
        }
        methods[method] = summary
    return methods


def build_results(records: Sequence[EpisodeRecord], settings: dict) -> dict:
    """The whole `results.json` object (see the module docstring)."""
    conditions = {
        condition: {"methods": summarise_methods([r for r in records if r.condition == condition])}
        for condition in _ordered_unique([r.condition for r in records])
    }
    results = {"schema_version": RESULTS_SCHEMA_VERSION, "settings": settings, "conditions": conditions}
    if len(conditions) == 1:
        results["methods"] = next(iter(conditions.values()))["methods"]
    return results
