# Exercised by tests/test_bench_children.py
"""`lilac bench eval`: episodes per second of the full evaluation harness on the acceptance mix.

The harness (simulated user -> session loop -> controller -> safety filter -> SimRobot, task
checks, records) runs one episode grid in `--workers` (default 2) worker processes; the time
includes starting the workers and loading the models, as a real `lilac eval` run pays it. With
`--runs` (folders from `lilac train` holding lilac, lila, nolang and imitation models) the grid is
the acceptance mix: every method, every task and condition, the oracle and the population,
`--episodes` per cell (default 2: 300 episodes). Without it only the methods that need no run
folder or have the demo's cached LILAC run (`lilac demo` trains it) are run, and the result says so.

Each repeat (3, or 1 with --quick) runs the grid in a fresh Python process, so every repeat pays
process start-up too. `--baseline CODE_DIR` (a checkout of another commit, e.g. made with
`git worktree add /tmp/base COMMIT`) runs the very same grid with that code, alternating with
this code in every repeat (the order flips each repeat), so both see the same machine load; the
result then gives both rates, their ratio, and whether both produced byte-identical episode
records (`episodes.jsonl` of `lilac eval`), which a change that claims to change speed only must.
When Ray is installed, the same grid then runs once on `--workers` Ray actors of a private local
Ray instance: the time of starting that instance is reported apart (`ray.start_seconds`; a
standing cluster does not pay it), the rest is timed as the pool's is, and the records are
compared with the pool's (`ray.identical_episodes`).

    episodes_per_second = episodes / seconds of `run_episodes` (pool start, worker start and
                          model loading included), median over the repeats, each in `repeat_...`
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
from pathlib import Path

from lilac_robot.bench._children import checked_code_dir, run_child, this_code_dir
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS, USER_GROUP_NAMES
from lilac_robot.methods import METHODS
from lilac_robot.intents import TASK_IDS

TARGET_EPISODES_PER_SECOND = 10.0


def default_methods() -> tuple[tuple[str, ...], dict[str, Path]]:
    """Methods that run without --runs: the end-effector baseline, plus LILAC from the demo's cache."""
    from lilac_robot.evaluation.demo import demo_cache_dir

    run = demo_cache_dir() / "run-lilac"
    if (run / "config.json").is_file():
        return ("lilac", "endeff"), {"lilac": run}
    return ("endeff",), {}


def _summary(results: list[dict]) -> dict:
    rates = [round(r["episodes"] / r["seconds"], 3) for r in results]
    return {
        "episodes_per_second": round(statistics.median(rates), 3),
        "repeat_episodes_per_second": rates,
        "repeat_seconds": [round(r["seconds"], 1) for r in results],
    }


def run(args: argparse.Namespace) -> dict:
    from lilac_robot.evaluation.harness import resolve_method_runs

    quick = getattr(args, "quick", False)
    runs = getattr(args, "runs", None)
    if runs:
        methods, run_dirs = METHODS, resolve_method_runs([Path(r) for r in runs], METHODS)
    else:
        methods, run_dirs = default_methods()
    episodes = getattr(args, "episodes", None) or (1 if quick else 2)
    workers = getattr(args, "workers", None) or 2
    repeats = 1 if quick else 3
    baseline = getattr(args, "baseline", None)
    codes = {"current": this_code_dir()}
    if baseline is not None:
        codes["baseline"] = checked_code_dir(Path(baseline))
    plan = {
        "methods": list(methods),
        "tasks": list(TASK_IDS),
        "conditions": list(EVALUATION_CONDITIONS),
        "users": list(USER_GROUP_NAMES),
        "episodes": episodes,
        "workers": workers,
        "run_dirs": {method: str(path) for method, path in run_dirs.items()},
    }
    load_before = [round(x, 2) for x in os.getloadavg()]
    results: dict[str, list[dict]] = {name: [] for name in codes}
    for repeat in range(repeats):
        order = list(codes) if repeat % 2 == 0 else list(reversed(codes))
        for name in order:
            results[name].append(run_child("eval", codes[name], plan))
    current = results["current"]
    report = {
        **_summary(current),
        "target_episodes_per_second": TARGET_EPISODES_PER_SECOND,
        "workers": workers,
        "episodes": current[0]["episodes"],
        "repeats": repeats,
        "mix": {key: plan[key] for key in ("methods", "tasks", "conditions", "users")} | {"episodes_per_cell": episodes},
        "acceptance_mix": tuple(methods) == METHODS,
        "simulated_seconds_per_episode": round(current[0]["simulated_s"] / max(1, current[0]["episodes"]), 2),
        "success_rate": round(current[0]["successes"] / max(1, current[0]["episodes"]), 3),
        "episodes_sha256": current[0]["episodes_sha256"],
        "load_average_before": load_before,
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "cpu_count": os.cpu_count(),
        "note": "includes process start, worker start-up and model loading"
        + ("" if runs else "; no --runs: not the acceptance mix (methods without a run folder only)"),
    }
    if importlib.util.find_spec("ray") is not None:
        on_ray = run_child("eval", codes["current"], plan | {"executor": "ray"})
        report["ray"] = {
            "episodes_per_second": round(on_ray["episodes"] / on_ray["seconds"], 3),
            "wall_seconds": round(on_ray["seconds"], 1),
            "start_seconds": round(on_ray["ray_start_seconds"], 2),
            "workers": workers,
            "identical_episodes": on_ray["episodes_sha256"] == current[0]["episodes_sha256"],
        }
    else:
        report["ray"] = {"note": "Ray is not installed (pip install -e '.[ray]')"}
    if baseline is not None:
        base = results["baseline"]
        digests = {r["episodes_sha256"] for r in current + base}
        report["baseline"] = {
            "code": str(codes["baseline"]),
            **_summary(base),
            "speedup": round(report["episodes_per_second"] / _summary(base)["episodes_per_second"], 3),
            "repeat_speedups": [round(b["seconds"] / c["seconds"], 3) for c, b in zip(current, base)],
            "episodes_identical": len(digests) == 1,
        }
    return report
