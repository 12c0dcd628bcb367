# Exercised by tests/test_teleop_bench.py
"""`lilac bench teleop`: time one full control step of the session loop in simulation.

A step is: poll the input source, the controller's step (for latent actions: decode), the safety
filter, the differential IK, and the command into the simulated arm, then the observation. The
simulated arm's physics (MuJoCo substeps) runs inside the command but is not part of the control
computation a real robot would need, so it is timed separately and subtracted:

    step_ms          = wall time of one loop iteration (timing from the session log)
    physics_ms       = time inside World.step during that iteration
    step_ms_excluding_physics = step_ms - physics_ms      (what `step_p50_ms`/`step_p99_ms` report)
    step_cpu_ms      = this thread's CPU time (`time.thread_time_ns`) over the same span, minus the
                       thread CPU time inside World.step      (`step_cpu_p50_ms`/`step_cpu_p99_ms`)

The span of a step is the wall-clock step's: from the end of the previous step's log record to the
start of its own (building and writing the record is not part of the control step). On shared cores a wall-clock p99 measures the
neighbours' time slices as much as the code; CPU time counts only what this thread ran, so
`step_cpu_p99_ms` (target < 1 ms) is the figure that follows the code.

Two controllers are timed, each for N steps (300, or 60 with --quick) after 30 warm-up steps at
10 Hz with a slowly rotating stick: end-effector control (top-level figures) and LILAC (under
`lilac`: decode through its numpy runtime). The LILAC model has the default architecture but is
trained for one epoch on synthetic episodes: decoding costs the same whatever the weights. Its
instruction is given in the first warm-up step, so the timed steps are steady-state decodes (the
utterance's own latency is `lilac bench models`' correction latency).

The machine may be shared, so the 1/5/15-minute load averages before and after are recorded: p99
on a loaded machine measures the scheduler's preemptions as much as the code (run with
`nice -n 0` when `uptime` is low).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

WARMUP_STEPS = 30
RATE_HZ = 10.0
INSTRUCTION = "put the banana in the basket"


def _percentiles(values_ms: list[float]) -> dict[str, float]:
    array = np.asarray(values_ms)
    return {"p50": float(np.percentile(array, 50)), "p99": float(np.percentile(array, 99)), "max": float(array.max())}


def _time_steps(controller: Any, steps: int, first_utterance: str | None, tmp: Path) -> dict[str, Any]:
    """Run `controller` through a session on a fresh simulated arm and summarise the step times."""
    from lilac_robot.control.base import UserInput
    from lilac_robot.robot.safety import SafetyFilter
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.teleop.input import ScriptedInput
    from lilac_robot.teleop.log import SessionLogWriter, read_session_log
    from lilac_robot.teleop import session as session_module
    from lilac_robot.teleop.session import run_session

    total = WARMUP_STEPS + steps
    backend = SimRobot(control_rate_hz=RATE_HZ)
    robot = SafetyFilter(backend)
    robot.reset(0)
    physics_s: list[float] = []
    physics_cpu_ns: list[int] = []
    world_step = backend.world.step

    def timed_world_step(n_substeps: int = 1) -> None:
        started, started_cpu = time.perf_counter(), time.thread_time_ns()
        world_step(n_substeps)
        physics_cpu_ns[-1] += time.thread_time_ns() - started_cpu
        physics_s[-1] += time.perf_counter() - started

    backend.world.step = timed_world_step  # type: ignore[method-assign]  # bench-only instrumentation
    angles = np.linspace(0.0, 4 * np.pi, total)
    script = [UserInput(z=0.6 * np.array([np.cos(a), np.sin(a)])) for a in angles]
    script[0] = UserInput(utterance=first_utterance) if first_utterance else script[0]

    class _PhysicsMarker(ScriptedInput):
        def poll(self, observation, control_space):
            physics_s.append(0.0)  # a new step begins
            physics_cpu_ns.append(0)
            return super().poll(observation, control_space)

    log_path = tmp / f"bench-{len(list(tmp.iterdir()))}.jsonl"
    log = SessionLogWriter(log_path, {"bench": True})
    # Thread CPU time at the entry and exit of the session's per-step log call (`_log_step`, which
    # runs right after the step's observation, where the wall-clock step ends): step i runs from
    # the exit of call i - 1 (or the session's start) to the entry of call i.
    log_marks: list[tuple[int, int]] = []
    log_step = session_module._log_step

    def marked_log_step(*args: Any) -> None:
        entry = time.thread_time_ns()
        log_step(*args)
        log_marks.append((entry, time.thread_time_ns()))

    controller.reset(robot.observe())
    wall_started = time.perf_counter()
    setattr(session_module, "_log_step", marked_log_step)  # bench-only instrumentation (a different signature)
    try:
        log_marks.append((0, time.thread_time_ns()))  # the session starts here
        result = run_session(robot, controller, _PhysicsMarker(script), log=log, pace_wall_clock=False)
    finally:
        session_module._log_step = log_step
    wall_s = time.perf_counter() - wall_started
    log.close()
    robot.close()
    records = read_session_log(log_path).steps
    step_ms = [sum(r["timing_ms"].values()) for r in records][WARMUP_STEPS:]
    physics_ms = [1e3 * p for p in physics_s[: len(records)]][WARMUP_STEPS:]
    control_ms = [s - p for s, p in zip(step_ms, physics_ms)]
    step_cpu_ms = [1e-6 * (log_marks[i + 1][0] - log_marks[i][1] - physics_cpu_ns[i]) for i in range(len(records))][WARMUP_STEPS:]
    control, full, physics = _percentiles(control_ms), _percentiles(step_ms), _percentiles(physics_ms)
    cpu = _percentiles(step_cpu_ms)
    timed = records[WARMUP_STEPS:]
    parts = {name: _percentiles([r["timing_ms"][name] for r in timed])["p50"] for name in ("input", "controller", "observe")}
    parts["safety_filter_and_ik"] = _percentiles([r["timing_ms"]["robot"] - p for r, p in zip(timed, physics_ms)])["p50"]
    moving = sum(any(r["sent"]["twist_base"]) for r in timed if r["sent"] is not None)
    return {
        "steps_timed": len(control_ms),
        "steps_moving": moving,
        "outcome": result.outcome,
        "step_p50_ms": control["p50"],
        "step_p99_ms": control["p99"],
        "step_max_ms": control["max"],
        "step_cpu_p50_ms": cpu["p50"],
        "step_cpu_p99_ms": cpu["p99"],
        "step_cpu_max_ms": cpu["max"],
        "step_with_physics_p50_ms": full["p50"],
        "step_with_physics_p99_ms": full["p99"],
        "physics_p50_ms": physics["p50"],
        "physics_p99_ms": physics["p99"],
        "p50_ms_by_part": parts,
        "rate_achievable_hz_excluding_physics": 1e3 / control["p99"],
        "rate_achieved_hz_with_physics": result.steps / wall_s,
        # The accounting, as measured on this run's clocks: physics is inside the step, and the
        # step without it (wall and thread CPU time) is shorter than the step with it.
        "accounting_holds": bool(physics["p50"] < full["p50"] and control["p50"] < full["p50"] and cpu["p50"] < full["p50"]),
    }


def _lilac_controller(tmp: Path) -> Any:
    """A LILAC controller on a default-size model trained for one epoch on synthetic episodes."""
    from lilac_robot.control.latent import LatentActionController
    from lilac_robot.models.runtime import LatentActionRuntime
    from lilac_robot.models.synthetic import synthetic_episodes
    from lilac_robot.models.training import TrainConfig, train

    run_dir = tmp / "lilac"
    train(synthetic_episodes(seed=0, per_task=2, per_correction=1, steps=20), TrainConfig(model="lilac", epochs=1), run_dir, progress=False)
    return LatentActionController(LatentActionRuntime.load(run_dir), "lilac")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Time the steps (see the module docstring) and return the JSON result."""
    from lilac_robot.control.endeff import EndEffectorController

    load_before = os.getloadavg()
    steps = 60 if getattr(args, "quick", False) else 300
    with tempfile.TemporaryDirectory() as tmp:
        endeff = _time_steps(EndEffectorController(), steps, None, Path(tmp))
        lilac = _time_steps(_lilac_controller(Path(tmp)), steps, INSTRUCTION, Path(tmp))
    return {
        "controller": "endeff",
        **endeff,
        "lilac": lilac,
        "target_step_p99_ms": 1.0,
        "target_step_cpu_p99_ms": 1.0,
        "machine": f"{platform.machine()} {os.cpu_count()} cpus, python {platform.python_version()}",
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
    }
