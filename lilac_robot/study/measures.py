# Exercised by tests/test_study_design.py, tests/test_study_simulated.py
"""What a study reads from one episode's session log: how it ended and what the participant did.

Every figure is computed from the log alone, the same way for people and simulated participants:

    time_s          robot time from the first step's observation to the last commanded step's
                    next observation, s (a trial ends at the task's verdict, its time limit, the
                    participant's stop button or the proctor's stop)
    input_jerk      `evaluation.metrics.input_jerk` of the stick z of every commanded step
                    (deflection / s^3; the paper's Fig. 4 jerk)
    utterances      utterances said
    corrections     utterances understood as a correction or an in-between (accepted, intent not a task)
    mode_switches   presses of the mode button (end-effector control)
    gripper_presses presses of the gripper button
    task_success, task_failure_cause   the simulated task's verdict from the log's end record
                    (None on a real robot, where the proctor scores the trial)

An episode is *finished* when its log has an end record whose outcome is neither "interrupted"
(Ctrl-C) nor "error" (an internal error); anything else (a killed process leaves no end record) is
run again when the study resumes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from lilac_robot.evaluation.metrics import input_jerk
from lilac_robot.intents import TASK_IDS
from lilac_robot.teleop.log import SessionLog

UNFINISHED_OUTCOMES: Final[frozenset[str]] = frozenset({"interrupted", "error"})
CAUSE_OF_OUTCOME: Final[dict[str, str]] = {
    "stopped": "gave-up",
    "finished": "stopped-by-proctor",
    "done": "timeout",
    "max-steps": "timeout",
}


@dataclass(frozen=True)
class EpisodeMeasures:
    """The module docstring's figures for one episode, plus its outcome and reason."""

    outcome: str
    reason: str
    steps: int
    time_s: float
    input_jerk: float
    utterances: int
    corrections: int
    mode_switches: int
    gripper_presses: int
    task_success: bool | None
    task_failure_cause: str | None

    def to_json(self) -> dict[str, Any]:
        """As plain JSON values."""
        return asdict(self)

    def failure_cause(self, success: bool) -> str | None:
        """None on success; else the task's cause, or what ended the episode (`CAUSE_OF_OUTCOME`:
        the participant's stop is "gave-up", a time limit "timeout")."""
        if success:
            return None
        return self.task_failure_cause or CAUSE_OF_OUTCOME.get(self.outcome, self.outcome)


def is_finished(log: SessionLog) -> bool:
    """Whether the episode ended in a way a study keeps (module docstring)."""
    return log.end is not None and log.end.get("outcome") not in UNFINISHED_OUTCOMES


def measure_episode(log: SessionLog) -> EpisodeMeasures:
    """The figures of the module docstring for a finished episode's `log`."""
    if not is_finished(log):
        raise ValueError("measure_episode needs a finished episode's log (an end record, not interrupted)")
    commanded = [step for step in log.steps if step["command"] is not None]
    rate_hz = float(log.header["control_rate_hz"])
    z = np.asarray([step["input"]["z"] for step in commanded], dtype=float).reshape(-1, 2)
    time_s = float(commanded[-1]["next_time_s"] - log.steps[0]["observation"]["time_s"]) if commanded else 0.0
    parses = [step["parse"] for step in log.steps if step["input"]["utterance"] and step["parse"] is not None]
    task = (log.end or {}).get("task")
    assert log.end is not None, "a finished episode's log has its end record"
    return EpisodeMeasures(
        outcome=str(log.end["outcome"]),
        reason=str(log.end.get("reason", "")),
        steps=len(commanded),
        time_s=time_s,
        input_jerk=input_jerk(z, rate_hz),
        utterances=sum(1 for step in log.steps if step["input"]["utterance"]),
        corrections=sum(1 for p in parses if p.get("accepted") and p.get("intent") not in (*TASK_IDS, "stop", None)),
        mode_switches=sum(1 for step in log.steps if step["input"]["cycle_mode"]),
        gripper_presses=sum(1 for step in log.steps if step["input"]["gripper_toggle"]),
        task_success=None if task is None else bool(task["success"]),
        task_failure_cause=None if task is None else task.get("failure_cause"),
    )
