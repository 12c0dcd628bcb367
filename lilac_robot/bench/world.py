"""`lilac bench world`: simulated seconds per wall second for the scripted expert at 10 Hz.

One process, one `SimRobot` at 10 Hz control (500 Hz physics); the expert runs every task on a
few seeds (3, or 1 with --quick), and the whole set is repeated (3 times, once with --quick); a
first warm-up episode, which also compiles the model and settles the marbles, is excluded.
Reported per task (all repeats together) and in total:

    real_time_factor      = the median over the repeats of simulated s / wall s   (the target: >= 50;
                            every repeat's figure is in `repeat_real_time_factors`: on this shared
                            machine one code's figure moves by up to 1.4x between runs)
    cpu_real_time_factor  = simulated s / this process's CPU s
    physics_cpu_share     = CPU s inside `World.step` (MuJoCo substeps and the grasp assist)
                            / all CPU s; the rest is the expert, the IK, the task checks and
                            the observations

Also `world_build_ms`: building a `World` once the scene is compiled, with a fresh copy of the
model (`fresh_model`, another World still holds the first) and with a released model handed out
again (`reused_model`, the evaluation harness's one-World-per-episode case; see
`world.scene.build_model`).

On the shared 2-core machine other processes take turns on the cores, so the wall figure depends
on the load as much as on the code: the CPU figure is what the code costs, and the 1/5/15-minute
load averages before and after are recorded (run with `nice -n 0` when `uptime` is low).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from lilac_robot.intents import TASK_IDS

TARGET_REAL_TIME_FACTOR = 50.0
CONTROL_RATE_HZ = 10.0
WARMUP_SEED = 999


def _load_averages() -> list[float]:
    return [round(value, 2) for value in os.getloadavg()]


def _world_build_ms(world_class: type) -> dict[str, float]:
    """Milliseconds to build a World with a fresh model copy, then with that model reused."""
    started = time.perf_counter()
    world = world_class(1)
    fresh_s = time.perf_counter() - started
    del world  # nothing else holds its model now
    started = time.perf_counter()
    world_class(2)
    reused_s = time.perf_counter() - started
    return {"fresh_model": round(fresh_s * 1e3, 1), "reused_model": round(reused_s * 1e3, 1)}


def run(args: argparse.Namespace) -> dict:
    from lilac_robot.data.expert import rollout
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.scene import World

    seeds = range(1) if args.quick else range(3)
    repeats = 1 if args.quick else 3
    load_before = _load_averages()
    world = World(0)
    physics_cpu_s = [0.0]
    world_step = world.step

    def timed_world_step(n_substeps: int = 1) -> None:
        started = time.process_time()
        world_step(n_substeps)
        physics_cpu_s[0] += time.process_time() - started

    world.step = timed_world_step  # type: ignore[method-assign]  # bench-only instrumentation
    rollout(SimRobot(world, control_rate_hz=CONTROL_RATE_HZ, task=TASK_IDS[0]), TASK_IDS[0], WARMUP_SEED)
    by_task = {task: {"sim": 0.0, "wall": 0.0, "cpu": 0.0, "physics": 0.0} for task in TASK_IDS}
    repeat_factors: list[float] = []
    successes = episodes = 0
    for _ in range(repeats):
        repeat_sim_s = repeat_wall_s = 0.0
        for task in TASK_IDS:
            robot = SimRobot(world, control_rate_hz=CONTROL_RATE_HZ, task=task)
            sim_s = 0.0
            physics_cpu_s[0] = 0.0
            wall0, cpu0 = time.perf_counter(), time.process_time()
            for seed in seeds:
                result = rollout(robot, task, seed)
                sim_s += result.sim_time_s
                successes += result.success
                episodes += 1
            wall_s, cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
            for key, value in (("sim", sim_s), ("wall", wall_s), ("cpu", cpu_s), ("physics", physics_cpu_s[0])):
                by_task[task][key] += value
            repeat_sim_s += sim_s
            repeat_wall_s += wall_s
        repeat_factors.append(round(repeat_sim_s / repeat_wall_s, 1))
    totals = {key: sum(t[key] for t in by_task.values()) for key in ("sim", "wall", "cpu", "physics")}
    per_task = {
        task: {
            "real_time_factor": round(t["sim"] / t["wall"], 1),
            "cpu_real_time_factor": round(t["sim"] / t["cpu"], 1),
            "physics_cpu_share": round(t["physics"] / t["cpu"], 2),
            "simulated_s": round(t["sim"] / repeats, 1),
        }
        for task, t in by_task.items()
    }
    return {
        "world_build_ms": _world_build_ms(World),
        "real_time_factor": float(statistics.median(repeat_factors)),
        "repeat_real_time_factors": repeat_factors,
        "cpu_real_time_factor": round(totals["sim"] / totals["cpu"], 1),
        "physics_cpu_share": round(totals["physics"] / totals["cpu"], 2),
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "per_task": per_task,
        "simulated_s": round(totals["sim"] / repeats, 1),
        "episodes": episodes,
        "repeats": repeats,
        "expert_success_rate": successes / episodes,
        "control_rate_hz": CONTROL_RATE_HZ,
        "physics_dt_s": world.model.opt.timestep,
        "load_average_before": load_before,
        "load_average_after": _load_averages(),
        "cpu_count": os.cpu_count(),
    }
