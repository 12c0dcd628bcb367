# Exercised by tests/test_evaluation_report.py
"""`EpisodeRecord`: what one evaluated episode leaves behind, and its JSON-lines form.

A record holds the per-episode measures (definitions in `evaluation.metrics`) and the trace the
figures need: the tool-centre-point path (base frame, metres) and, per step, whether a language
correction was in force (drawn dashed, as in the paper's Figs. 3, 6 and 7). `events` is the
plain-words story of the episode: (time s, text) pairs such as (1.2, 'said "a bit to the left"').
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lilac_robot.errors import UserInputError


@dataclass
class EpisodeRecord:
    """One evaluated episode.

    Attributes:
        method: controller evaluated ("lilac", "lila", "endeff", "nolang", "imitation").
        task: task id from `intents.TASK_IDS`.
        condition: "nominal" | "shifted" | "ambiguous".
        user: simulated user name ("oracle", "user-1", ...).
        seed: scene seed (it determines the layout and the user's noise).
        success: the task's physical success check passed.
        failure_cause: None on success, else the task's cause ("timeout", "dropped", ...).
        time_s: simulated seconds until success, or until the episode ended on failure.
        corrections: correction utterances the user said.
        mode_switches: end-effector mode-cycle presses.
        input_jerk: mean input jerk, deflection / s^3 (`metrics.input_jerk`).
        path_length_m: tool-centre-point path length, m.
        ee_path_base: (T, 3) TCP positions, base frame, m.
        correction_active: (T,) whether a correction's control space was in force at each step.
        events: (time s, description) of what happened, in order.
    """

    method: str
    task: str
    condition: str
    user: str
    seed: int
    success: bool
    failure_cause: str | None
    time_s: float
    corrections: int
    mode_switches: int
    input_jerk: float
    path_length_m: float
    ee_path_base: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    correction_active: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    events: list[tuple[float, str]] = field(default_factory=list)

    def to_json(self) -> dict:
        """A JSON-serialisable dict (arrays as nested lists, positions rounded to 0.1 mm)."""
        value = asdict(self)
        value["ee_path_base"] = np.round(self.ee_path_base, 4).tolist()
        value["correction_active"] = [bool(flag) for flag in self.correction_active]
        value["events"] = [[round(float(t), 3), text] for t, text in self.events]
        return value

    @classmethod
    def from_json(cls, value: dict) -> "EpisodeRecord":
        """Inverse of `to_json`."""
        value = dict(value)
        value["ee_path_base"] = np.asarray(value.get("ee_path_base", []), dtype=float).reshape(-1, 3)
        value["correction_active"] = np.asarray(value.get("correction_active", []), dtype=bool)
        value["events"] = [(float(t), str(text)) for t, text in value.get("events", [])]
        return cls(**value)


def read_records(path: Path) -> list[EpisodeRecord]:
    """Read an `episodes.jsonl` file; a torn last line (interrupted write) is ignored."""
    path = Path(path)
    if not path.is_file():
        raise UserInputError(f"{path} does not exist; point at the episodes.jsonl of an evaluation output folder")
    lines = path.read_text(encoding="utf-8").splitlines()
    records = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append(EpisodeRecord.from_json(json.loads(line)))
        except (json.JSONDecodeError, TypeError, ValueError) as error:
            if number == len(lines):
                break  # torn final line of an interrupted run
            raise UserInputError(f"{path} line {number} is not an episode record ({error}); regenerate it with lilac eval") from None
    return records
