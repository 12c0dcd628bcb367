"""Re-run a logged session in simulation and check that it reproduces the same commands exactly.

The log's header names the controller, run, task, seed, control rate, safety limits and speeds;
the replay rebuilds them, feeds the logged inputs back through a `ScriptedInput` and runs the same
session loop flat out (no wall-clock pacing). Simulation and models are deterministic, so every
command must equal the logged one bit for bit; any difference is reported with its step. A session
logged on the real robot replays against simulated observations, so its commands may differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lilac_robot.robot.safety import SafetyLimits
from lilac_robot.teleop.factory import build_controller, build_sim_robot
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.log import SessionLog, command_to_json
from lilac_robot.teleop.session import StepInfo, run_session


@dataclass(frozen=True)
class ReplayReport:
    """How the replay compared with the log."""

    steps_logged: int
    commands_compared: int
    mismatches: int
    first_mismatch_step: int | None
    max_abs_difference: float
    outcome: str
    logged_outcome: str | None

    @property
    def identical(self) -> bool:
        """True when every logged command was reproduced exactly (and no command was missing)."""
        return self.mismatches == 0


def session_settings(header: dict) -> tuple[SafetyLimits, dict[str, float]]:
    """Safety limits and end-effector speeds recorded in a log header."""
    limits = SafetyLimits(**header["safety_limits"])
    speeds = {"linear_speed_mps": header["linear_speed_mps"], "angular_speed_radps": header["angular_speed_radps"]}
    return limits, speeds


def replay_session(log: SessionLog, run_dir: Path | None = None) -> ReplayReport:
    """Replay `log` in simulation (the header's run unless `run_dir` is given) and compare commands."""
    header = log.header
    limits, speeds = session_settings(header)
    run = run_dir if run_dir is not None else (Path(header["run"]) if header.get("run") else None)
    controller = build_controller(header["controller"], run, limits=limits, **speeds)
    robot, _ = build_sim_robot(header.get("task"), int(header["seed"]), float(header["control_rate_hz"]), limits)
    replayed: dict[int, dict] = {}

    def record(info: StepInfo) -> None:
        replayed[info.step] = command_to_json(info.command.twist_base, info.command.gripper)

    try:
        controller.reset(robot.observe())
        result = run_session(robot, controller, ScriptedInput(log.inputs()), on_step=record, pace_wall_clock=False)
    finally:
        robot.close()
    logged = {step["step"]: step["command"] for step in log.steps if step["command"] is not None}
    mismatches, first, worst = 0, None, 0.0
    for step, command in sorted(logged.items()):
        again = replayed.get(step)
        if again == command:
            continue
        mismatches += 1
        first = step if first is None else first
        if again is not None:
            worst = max(worst, float(np.max(np.abs(np.subtract(again["twist_base"], command["twist_base"])))))
    return ReplayReport(
        steps_logged=len(log.steps),
        commands_compared=len(logged),
        mismatches=mismatches,
        first_mismatch_step=first,
        max_abs_difference=worst,
        outcome=result.outcome,
        logged_outcome=log.end["outcome"] if log.end else None,
    )
