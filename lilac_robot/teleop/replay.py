# Exercised by tests/test_console_browser.py, tests/test_session.py
"""Re-run a logged session in simulation and check that it reproduces the same commands exactly.

The log's header names the controller, run, task, seed, control rate, safety limits and speeds;
the replay rebuilds them, feeds the logged inputs back through a `ScriptedInput` and runs the same
session loop flat out (no wall-clock pacing). Simulation and models are deterministic, so every
command must equal the logged one bit for bit; any difference is reported with its step. A session
logged on the real robot replays against simulated observations, so its commands may differ.

A log of the browser console may name the scene condition and the exemplar-index version in force
at its start (`condition`, `index_version` in the header) and index changes taught during it
(`index` events): the replay lays out the same scene, loads the same saved index versions of the
run and puts each in force before the step it was in force from, so taught phrases replay too.

The safety limits are never taken from the log: a log is a file anyone can edit, and one that
raised them would have the replay command the arm beyond them. The replay runs under this
version's `SafetyLimits()` (the only limits `lilac teleop` and `lilac record` run under), the
end-effector speeds it reads must lie within them, and the report names every recorded limit
that differs (a log from a version with other limits, or an edited one): its commands may differ.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lilac_robot.control.base import Controller, ControlSpace, UserInput
from lilac_robot.control.takeover import TakeoverController
from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import Observation
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.teleop.factory import build_controller, build_sim_robot, language_runtime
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
    logged_limits_ignored: tuple[str, ...] = ()
    """`SafetyLimits` fields the log records with values other than this version's (which were used)."""

    @property
    def identical(self) -> bool:
        """True when every logged command was reproduced exactly (and no command was missing)."""
        return self.mismatches == 0


def session_speeds(header: dict) -> dict[str, float]:
    """The end-effector speeds a log header records (m/s, rad/s); `UserInputError` unless they are numbers."""
    speeds = {}
    for key in ("linear_speed_mps", "angular_speed_radps"):
        value = header.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserInputError(
                f"the session log's header has {key} {value!r}, not a finite number; pass a log lilac teleop or lilac record wrote"
            )
        speeds[key] = float(value)
    return speeds


def limits_differing(header: dict, limits: SafetyLimits) -> tuple[str, ...]:
    """Names of the `limits` fields the header's `safety_limits` records otherwise (or not at all)."""
    logged = header.get("safety_limits")
    logged = logged if isinstance(logged, dict) else {}
    ours = json.loads(json.dumps(asdict(limits)))  # tuples as JSON lists, as the log holds them
    return tuple(name for name, value in ours.items() if logged.get(name) != value)


def replay_session(log: SessionLog, run_dir: Path | None = None) -> ReplayReport:
    """Replay `log` in simulation (the header's run unless `run_dir` is given) under this version's
    safety limits, and compare commands."""
    header = log.header
    limits = SafetyLimits()
    speeds = session_speeds(header)
    run = run_dir if run_dir is not None else (Path(header["run"]) if header.get("run") else None)
    controller = build_controller(header["controller"], run, limits=limits, **speeds)
    source = _IndexChangingInput(log, controller)
    if header.get("takeover"):
        controller = TakeoverController(controller, build_controller("endeff", None, limits=limits, **speeds))
    robot, _ = build_sim_robot(
        header.get("task"), int(header["seed"]), float(header["control_rate_hz"]), limits, header.get("condition", "nominal")
    )
    replayed: dict[int, dict] = {}

    def record(info: StepInfo) -> None:
        replayed[info.step] = command_to_json(info.command.twist_base, info.command.gripper)

    try:
        controller.reset(robot.observe())
        result = run_session(robot, controller, source, on_step=record, pace_wall_clock=False)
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
        logged_limits_ignored=limits_differing(header, limits),
    )


class _IndexChangingInput(ScriptedInput):
    """The logged inputs, with the logged exemplar-index versions put in force before their steps."""

    def __init__(self, log: SessionLog, controller: Controller) -> None:
        super().__init__(log.inputs())
        changes = [(int(e["step"]), int(e["version"])) for e in log.events if e.get("type") == "index"]
        start = log.header.get("index_version")
        self._runtime = language_runtime(controller)
        if (changes or start) and self._runtime is None:
            raise UserInputError(
                f"the log changes the exemplar index, but its {log.header.get('controller')} controller has none; pass a log of a language controller"
            )
        self._changes = ([(0, int(start))] if start is not None else []) + changes
        self._step = 0

    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        from lilac_robot.models.runtime import IndexChange

        for step, version in self._changes:
            if step == self._step:
                self._runtime.use_index(IndexChange("replay", version, self._runtime.saved_index(version)))  # type: ignore[union-attr]
        self._step += 1
        return super().poll(observation, control_space)
