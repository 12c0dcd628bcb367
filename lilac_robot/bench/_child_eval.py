# Exercised by tests/test_bench_children.py
"""Run one evaluation grid with the checkout on PYTHONPATH (see `_children.py`); `bench eval`'s worker.

Arguments: methods, tasks, conditions, users (a list of user groups, run in one pool), episodes
(per cell), workers, run_dirs, and optionally executor ("ray": the workers as actors of a private
local Ray instance, started first; only for checkouts that have the Ray executor). Result: the
seconds of `run_episodes` (pool start, worker start, model loading and episodes), the episode
count, successes, simulated seconds, the SHA-256 of the records as `lilac eval` writes them to
episodes.jsonl, and with Ray the seconds it took to start (`ray_start_seconds`).
"""

import hashlib
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

from lilac_robot.evaluation.harness import EvaluationConfig, run_episodes
from lilac_robot.evaluation.plan import plan_episodes


def main() -> None:
    plan = json.loads(sys.argv[1])
    methods, tasks, conditions = tuple(plan["methods"]), tuple(plan["tasks"]), tuple(plan["conditions"])
    specs = [spec for users in plan["users"] for spec in plan_episodes(methods, tasks, conditions, users, plan["episodes"])]
    executor: dict[str, Any] = {"executor": "ray"} if plan.get("executor") == "ray" else {}
    config = EvaluationConfig(
        methods=methods,
        tasks=tasks,
        conditions=conditions,
        users=plan["users"][0],
        episodes=plan["episodes"],
        run_dirs={method: Path(path) for method, path in plan["run_dirs"].items()},
        workers=plan["workers"],
        **executor,
    )
    ray_start_seconds = None
    if executor:
        import ray

        started = time.perf_counter()
        ray.init(address="local", num_cpus=plan["workers"], include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
        ray_start_seconds = time.perf_counter() - started
    try:
        started = time.perf_counter()
        records, interrupted = run_episodes(config, specs, progress=False)
        seconds = time.perf_counter() - started
    finally:
        if executor:
            ray.shutdown()
    lines = "".join(json.dumps(record.to_json()) + "\n" for record in records)
    Path(plan["result_path"]).write_text(
        json.dumps(
            {
                "seconds": seconds,
                "episodes": len(records),
                "interrupted": interrupted,
                "episodes_sha256": hashlib.sha256(lines.encode()).hexdigest(),
                "successes": sum(bool(record.success) for record in records),
                "simulated_s": sum(record.time_s for record in records),
                "ray_start_seconds": ray_start_seconds,
            }
        )
    )


# The guard matters: the harness's spawned workers import this script again as `__mp_main__`.
if __name__ == "__main__":
    main()
