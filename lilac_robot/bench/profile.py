# Exercised by tests/test_cli_bench.py
"""`lilac bench profile`: where an evaluation episode's CPU time goes, by part of the loop.

One process does what one evaluation worker does (`_child_profile.py`): it starts, imports the
harness, compiles the scene, loads every method's model, then runs the episodes of the grid one
after another with the main functions of the loop wrapped to count their exclusive thread CPU
time: physics (`mujoco.mj_step`), the grasp assist around it, IK, the rest of the simulated
robot's command, observations, task checks, the safety filter, controller decoding, language
(utterance -> exemplar and gate), the simulated user's expert and decision rules, the session
loop, logging, episode set-up and the runner's records. The grid is the evaluation grid of
`lilac bench eval` (with `--runs`: the acceptance mix, `--episodes` per cell, default 1).
`--baseline CODE_DIR` profiles the same grid with another checkout's code, for before/after tables.
Each code runs 3 times (once with --quick), alternating with the baseline, and every figure is the
median over its runs.

Reported per category: CPU ms per episode and its share of the episode CPU time; the start-up
phases in CPU seconds (paid once per worker process); `instrumentation_note` says what the
wrappers cost. CPU time, not wall time: a busy machine changes it less than the wall clock, but
on shared cores (hyper-threads, caches) still by up to ~25% between runs of the same code, which
is why the runs alternate.
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

from lilac_robot.bench._children import checked_code_dir, run_child, this_code_dir
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS, USER_GROUP_NAMES
from lilac_robot.methods import METHODS
from lilac_robot.intents import TASK_IDS


def _table(results: list[dict]) -> dict:
    """The median over repeats of every figure (CPU time still moves with the machine's load)."""
    first = results[0]
    episodes = first["episodes"]

    def median(values: list[float]) -> float:
        return float(statistics.median(values))

    total = median([r["episode_cpu_s"] for r in results])
    parts = {name: median([r["categories_cpu_s"].get(name, 0.0) for r in results]) for name in first["categories_cpu_s"]}
    categories = sorted(parts.items(), key=lambda item: -item[1])
    return {
        "episodes": episodes,
        "simulated_s_per_episode": round(first["simulated_s"] / episodes, 2),
        "episode_cpu_ms": round(1e3 * total / episodes, 1),
        "repeat_episode_cpu_ms": [round(1e3 * r["episode_cpu_s"] / episodes, 1) for r in results],
        "cpu_real_time_factor": round(first["simulated_s"] / total, 1),
        "by_part_ms_per_episode": {name: round(1e3 * seconds / episodes, 2) for name, seconds in categories},
        "by_part_share": {name: round(seconds / total, 3) for name, seconds in categories},
        "startup_cpu_s_per_worker": {
            name: round(median([r["startup_cpu_s"][name] for r in results]), 2) for name in first["startup_cpu_s"]
        },
        "not_instrumented": first["not_instrumented"],
    }


def run(args: argparse.Namespace) -> dict:
    from lilac_robot.bench.eval import default_methods
    from lilac_robot.evaluation.harness import resolve_method_runs

    runs = getattr(args, "runs", None)
    if runs:
        methods, run_dirs = METHODS, resolve_method_runs([Path(r) for r in runs], METHODS)
    else:
        methods, run_dirs = default_methods()
    episodes = getattr(args, "episodes", None) or 1
    plan = {
        "methods": list(methods),
        "tasks": list(TASK_IDS),
        "conditions": list(EVALUATION_CONDITIONS),
        "users": list(USER_GROUP_NAMES),
        "episodes": episodes,
        "run_dirs": {method: str(path) for method, path in run_dirs.items()},
    }
    if getattr(args, "quick", False):
        plan |= {"tasks": list(TASK_IDS[:1]), "conditions": ["nominal"], "users": ["oracle"]}
    codes = {"current": this_code_dir()}
    baseline = getattr(args, "baseline", None)
    if baseline is not None:
        codes["baseline"] = checked_code_dir(Path(baseline))
    repeats = 1 if getattr(args, "quick", False) else 3
    load_before = [round(x, 2) for x in os.getloadavg()]
    results: dict[str, list[dict]] = {name: [] for name in codes}
    for repeat in range(repeats):
        for name in list(codes) if repeat % 2 == 0 else list(reversed(codes)):
            results[name].append(run_child("profile", codes[name], plan))
    report = {name: _table(runs_of_code) for name, runs_of_code in results.items()}
    if baseline is not None:
        report["baseline"] = {"code": str(codes["baseline"]), **report["baseline"]}
    return report | {
        "repeats": repeats,
        "mix": {key: plan[key] for key in ("methods", "tasks", "conditions", "users")} | {"episodes_per_cell": episodes},
        "instrumentation_note": "each wrapped call reads the thread CPU clock twice (~1 us); that cost lands in the calling part",
        "load_average_before": load_before,
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }
