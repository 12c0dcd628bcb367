"""`lilac bench world`: simulated seconds per wall second for the scripted expert at 10 Hz.

One process, one `SimRobot`; the expert runs every task on a few seeds (the first episode, which
also compiles the model, is excluded). `real_time_factor` is total simulated time over total
wall time; `cpu_real_time_factor` uses this process's CPU time, which shows what the code costs
when other processes share the cores.
"""

from __future__ import annotations

import argparse
import os
import time

from lilac_robot.intents import TASK_IDS

TARGET_REAL_TIME_FACTOR = 50.0


def run(args: argparse.Namespace) -> dict:
    from lilac_robot.data.expert import rollout
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.scene import World

    seeds = range(1) if args.quick else range(3)
    world = World(0)
    rollout(SimRobot(world, task=TASK_IDS[0]), TASK_IDS[0], 999)  # warm-up
    sim_s = wall_s = cpu_s = 0.0
    per_task: dict[str, float] = {}
    successes = episodes = 0
    for task in TASK_IDS:
        robot = SimRobot(world, control_rate_hz=10.0, task=task)
        task_sim = 0.0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for seed in seeds:
            result = rollout(robot, task, seed)
            task_sim += result.sim_time_s
            successes += result.success
            episodes += 1
        task_wall = time.perf_counter() - wall0
        cpu_s += time.process_time() - cpu0
        wall_s += task_wall
        sim_s += task_sim
        per_task[task] = round(task_sim / task_wall, 1)
    return {
        "real_time_factor": round(sim_s / wall_s, 1),
        "cpu_real_time_factor": round(sim_s / cpu_s, 1),
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "per_task_real_time_factor": per_task,
        "simulated_s": round(sim_s, 1),
        "episodes": episodes,
        "expert_success_rate": successes / episodes,
        "control_rate_hz": 10.0,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(),
    }
