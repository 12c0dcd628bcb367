# Exercised by tests/test_world_bench.py
"""`lilac bench world`: simulated seconds per wall second for the scripted expert at 10 Hz, beside
the bare physics of the same episodes.

One process, one `SimRobot` at 10 Hz control (500 Hz physics); the expert runs every task on a
few seeds (3, or 1 with --quick). A first, untimed pass over the episode set (which also compiles
the model and settles the marbles) records the inputs of every `mujoco.mj_step` call the episodes
make: the count of substeps, `ctrl`, `act` (the servo references), `eq_active` and the grasp-assist
state (weld pose, switched-off contacts). Each repeat (3, or 1 with --quick) then times

* the loop: every episode run as usual (expert, safety filter, IK, task checks, observations,
  physics), and
* the physics only: every episode re-simulated from its reset state by the same `mj_step` calls
  with the recorded inputs written in before each call, nothing else; only the calls are timed.
  Physics is deterministic, so the re-simulation ends in exactly the recorded final state, as does
  every timed loop episode (`physics_replay_identical` says whether every one did).

Reported in total and per task (all repeats together):

    real_time_factor               = median over the repeats of simulated s / wall s of the loop
                                     (the target: >= 100; every repeat's in `repeat_real_time_factors`)
    physics_only_real_time_factor  = the same for the bare `mj_step` calls of the same episodes
    loop_share_of_physics_only     = median over the repeats of real_time_factor / physics_only_real_time_factor:
                                     how close the loop runs to the physics alone; a slow moment of the
                                     machine slows both, so this moves with the code, not the load
    cpu_real_time_factor (and physics_only_cpu_real_time_factor) = simulated s / CPU s of this process
    physics_cpu_share              = CPU s inside `World.step` (substeps and the grasp assist) / all CPU s

Also `world_build_ms`: building a `World` once the scene is compiled, with a fresh copy of the
model (`fresh_model`, another World still holds the first) and with a released model handed out
again (`reused_model`, the evaluation harness's one-World-per-episode case; see
`world.model_pool.build_model`).

On the shared 2-core machine other processes take turns on the cores, so the wall figures depend
on the load as much as on the code: the ratio and the CPU figures are what the code costs, and the
1/5/15-minute load averages before and after are recorded (run with `nice -n 0` when `uptime` is low).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import time
from collections.abc import Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from lilac_robot.intents import TASK_IDS

TARGET_REAL_TIME_FACTOR = 100.0
CONTROL_RATE_HZ = 10.0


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


@dataclass(frozen=True)
class StepCall:
    """The inputs of one `mj_step(model, data, nstep)` call: everything Python writes between calls."""

    nstep: int
    ctrl: np.ndarray
    act: np.ndarray
    eq_active: np.ndarray
    grasp_state: np.ndarray


@dataclass(frozen=True)
class EpisodeRecording:
    """One expert episode's `mj_step` calls and the physics state it ended in."""

    task: str
    seed: int
    calls: tuple[StepCall, ...]
    final_state: np.ndarray


@contextlib.contextmanager
def recording_step_calls(world, calls: list[StepCall]) -> Iterator[None]:
    """Record every `mujoco.mj_step` call on `world.data` into `calls` while the block runs.

    Bench-only instrumentation: `mujoco.mj_step` is replaced for the block and restored after.
    """
    real_step = mujoco.mj_step

    def recording_step(model: mujoco.MjModel, data: mujoco.MjData, nstep: int = 1) -> None:
        if data is world.data:
            calls.append(StepCall(nstep, data.ctrl.copy(), data.act.copy(), data.eq_active.copy(), world.grasp.get_state(data)))
        real_step(model, data, nstep=nstep)

    mujoco.mj_step = recording_step
    try:
        yield
    finally:
        mujoco.mj_step = real_step


def replay_physics(world, recording: EpisodeRecording) -> tuple[float, float, bool]:
    """Re-simulate `recording` by its bare `mj_step` calls: (wall s, CPU s of the calls, ended identical?)."""
    world.reset(recording.seed)
    model, data, grasp = world.model, world.data, world.grasp
    wall_s = cpu_s = 0.0
    for call in recording.calls:
        data.ctrl[:] = call.ctrl
        data.act[:] = call.act
        data.eq_active[:] = call.eq_active
        grasp.set_state(data, call.grasp_state)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        mujoco.mj_step(model, data, nstep=call.nstep)
        cpu_s += time.process_time() - cpu0
        wall_s += time.perf_counter() - wall0
    return wall_s, cpu_s, bool(np.array_equal(world.get_state(), recording.final_state))


def record_episodes(world, tasks: tuple[str, ...], seeds: range) -> list[EpisodeRecording]:
    """Run the expert on every (task, seed) and record each episode's `mj_step` calls."""
    from lilac_robot.teleop.expert_session import rollout
    from lilac_robot.robot.sim import SimRobot

    recordings = []
    for task in tasks:
        robot = SimRobot(world, control_rate_hz=CONTROL_RATE_HZ, task=task)
        for seed in seeds:
            calls: list[StepCall] = []
            with recording_step_calls(world, calls):
                rollout(robot, task, seed)
            recordings.append(EpisodeRecording(task, seed, tuple(calls), world.get_state()))
    return recordings


def _median(values: list[float], digits: int = 1) -> float:
    return round(float(statistics.median(values)), digits)


def run(args: argparse.Namespace) -> dict:
    from lilac_robot.teleop.expert_session import rollout
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.scene import World

    seeds = range(1) if args.quick else range(3)
    repeats = 1 if args.quick else 3
    load_before = _load_averages()
    world = World(0)
    recordings = record_episodes(world, TASK_IDS, seeds)
    physics_cpu_s = [0.0]
    world_step = world.step

    def timed_world_step(n_substeps: int = 1) -> None:
        started = time.process_time()
        world_step(n_substeps)
        physics_cpu_s[0] += time.process_time() - started

    world.step = timed_world_step  # type: ignore[method-assign]  # bench-only instrumentation
    keys = ("sim", "wall", "cpu", "physics", "replay_wall", "replay_cpu")
    by_task = {task: dict.fromkeys(keys, 0.0) for task in TASK_IDS}
    repeat_factors: list[float] = []
    repeat_physics_factors: list[float] = []
    repeat_shares: list[float] = []
    successes = episodes = 0
    replays_identical = True
    for _ in range(repeats):
        repeat = dict.fromkeys(("sim", "wall", "replay_wall"), 0.0)
        for task in TASK_IDS:
            robot = SimRobot(world, control_rate_hz=CONTROL_RATE_HZ, task=task)
            sim_s = 0.0
            physics_cpu_s[0] = 0.0
            wall0, cpu0 = time.perf_counter(), time.process_time()
            final_states = []
            for seed in seeds:
                result = rollout(robot, task, seed)
                final_states.append(world.get_state())
                sim_s += result.sim_time_s
                successes += result.success
                episodes += 1
            wall_s, cpu_s = time.perf_counter() - wall0, time.process_time() - cpu0
            replay_wall_s = replay_cpu_s = 0.0
            for recording, loop_state in zip([r for r in recordings if r.task == task], final_states):
                wall, cpu, identical = replay_physics(world, recording)
                replays_identical &= identical and bool(np.array_equal(loop_state, recording.final_state))
                replay_wall_s += wall
                replay_cpu_s += cpu
            figures = {
                "sim": sim_s,
                "wall": wall_s,
                "cpu": cpu_s,
                "physics": physics_cpu_s[0],
                "replay_wall": replay_wall_s,
                "replay_cpu": replay_cpu_s,
            }
            for key, value in figures.items():
                by_task[task][key] += value
            for key in repeat:
                repeat[key] += figures[key]
        repeat_factors.append(round(repeat["sim"] / repeat["wall"], 1))
        repeat_physics_factors.append(round(repeat["sim"] / repeat["replay_wall"], 1))
        repeat_shares.append(round(repeat["replay_wall"] / repeat["wall"], 3))
    totals = {key: sum(t[key] for t in by_task.values()) for key in keys}
    per_task = {
        task: {
            "real_time_factor": round(t["sim"] / t["wall"], 1),
            "physics_only_real_time_factor": round(t["sim"] / t["replay_wall"], 1),
            "cpu_real_time_factor": round(t["sim"] / t["cpu"], 1),
            "physics_only_cpu_real_time_factor": round(t["sim"] / t["replay_cpu"], 1),
            "physics_cpu_share": round(t["physics"] / t["cpu"], 2),
            "simulated_s": round(t["sim"] / repeats, 1),
        }
        for task, t in by_task.items()
    }
    return {
        "world_build_ms": _world_build_ms(World),
        "real_time_factor": _median(repeat_factors),
        "repeat_real_time_factors": repeat_factors,
        "physics_only_real_time_factor": _median(repeat_physics_factors),
        "repeat_physics_only_real_time_factors": repeat_physics_factors,
        "loop_share_of_physics_only": _median(repeat_shares, 3),
        "repeat_loop_shares_of_physics_only": repeat_shares,
        "physics_replay_identical": replays_identical,
        "cpu_real_time_factor": round(totals["sim"] / totals["cpu"], 1),
        "physics_only_cpu_real_time_factor": round(totals["sim"] / totals["replay_cpu"], 1),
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
