# Exercised by tests/test_teleop_cli.py, tests/test_console_browser.py
"""Session logs: append-only JSON lines, one record per control step, flushed as they happen.

A log is a text file of JSON objects, one per line:

    {"type": "header", "format": "lilac-session", "version": 1, ...session settings...}
    {"type": "step", "step": t, "input": ..., "parse": ..., "status": ..., "control_space": ...,
     "command": ..., "sent": ..., "observation": ..., "timing_ms": ...}      (one per step)
    {"type": "end", "reason": "...", "outcome": "...", "steps": n}            (absent after a crash)

Other record types are events between steps, kept in order in `SessionLog.events`: the browser
console writes `{"type": "index", "step": t, "action": "teach" | "undo", "version": v, ...}` when a
taught phrase (or an undo) puts index version v in force before step t (`lilac_robot.console`).

Each line is written and flushed when its step ends, so a crash loses at most the step in flight;
the file is fsynced every `fsync_interval_s` and on close. The reader accepts a torn last line (a
crash mid-write) and a missing end record; a damaged line anywhere else is an error. Floats are
written with Python's shortest round-trip repr, so values read back are bit-identical, which is
what lets `lilac replay` demand the same commands exactly.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from lilac_robot.control.base import ControllerStatus, ControlSpace, UserInput
from lilac_robot.errors import UserInputError
from lilac_robot.io import make_parent
from lilac_robot.robot.base import Observation

LOG_FORMAT = "lilac-session"
LOG_VERSION = 1


def _floats(values: Any) -> list:
    return np.asarray(values, dtype=float).tolist()


def user_input_to_json(user_input: UserInput) -> dict[str, Any]:
    """A `UserInput` as plain JSON values."""
    return {
        "z": _floats(user_input.z),
        "gripper_toggle": bool(user_input.gripper_toggle),
        "end_correction": bool(user_input.end_correction),
        "cycle_mode": bool(user_input.cycle_mode),
        "stop": bool(user_input.stop),
        "utterance": user_input.utterance,
        "takeover": bool(user_input.takeover),
    }


def user_input_from_json(record: dict[str, Any]) -> UserInput:
    """Inverse of `user_input_to_json`."""
    return UserInput(
        z=np.asarray(record["z"], dtype=float),
        gripper_toggle=record["gripper_toggle"],
        end_correction=record["end_correction"],
        cycle_mode=record["cycle_mode"],
        stop=record["stop"],
        utterance=record["utterance"],
        takeover=bool(record.get("takeover", False)),  # logs before takeovers existed have none
    )


def observation_to_json(observation: Observation) -> dict[str, Any]:
    """An `Observation` as plain JSON values (arrays as lists, objects by name)."""
    return {
        "time_s": float(observation.time_s),
        "joint_positions": _floats(observation.joint_positions),
        "joint_velocities": _floats(observation.joint_velocities),
        "ee_position_base": _floats(observation.ee_position_base),
        "ee_quat_base": _floats(observation.ee_quat_base),
        "gripper_width": float(observation.gripper_width),
        "object_positions_base": {name: _floats(p) for name, p in observation.object_positions_base.items()},
        "object_quats_base": {name: _floats(q) for name, q in observation.object_quats_base.items()},
    }


def command_to_json(twist_base: np.ndarray, gripper: float) -> dict[str, Any]:
    """A (twist_base, gripper) pair as JSON values."""
    return {"twist_base": _floats(twist_base), "gripper": float(gripper)}


def control_space_to_json(space: ControlSpace | None) -> dict[str, Any] | None:
    """The (2, 6) basis and label, or None."""
    return None if space is None else {"basis_twist_base": _floats(space.basis_twist_base), "label": space.label}


def parse_to_json(parse: Any) -> dict[str, Any] | None:
    """A `language.parser.ParseResult` (or anything with its fields) as JSON values."""
    if parse is None:
        return None
    fields = ("utterance", "exemplar", "intent", "similarity", "accepted", "alpha", "gate", "taught")
    record: dict[str, Any] = {}
    for name in fields:
        value = getattr(parse, name, None)
        record[name] = value.item() if isinstance(value, np.generic) else value
    closest = []
    for item in getattr(parse, "closest", ()) or ():
        text, similarity = (item.exemplar, item.similarity) if hasattr(item, "exemplar") else (item[0], item[1])
        closest.append([str(text), float(similarity)])
    record["closest"] = closest
    return record


def status_to_json(status: ControllerStatus) -> dict[str, Any]:
    """A `ControllerStatus` as JSON values."""
    return dataclasses.asdict(status)


class SessionLogWriter:
    """Appends header, step and end records to a new log file, flushing every record."""

    def __init__(self, path: Path, header: dict[str, Any], *, fsync_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise UserInputError(f"the session log {self.path} already exists; choose a new --log path")
        make_parent(self.path)
        self._file: TextIO | None = open(self.path, "x", encoding="utf-8")
        self._fsync_interval_s = fsync_interval_s
        self._last_fsync = time.monotonic()
        self.write({"type": "header", "format": LOG_FORMAT, "version": LOG_VERSION, **header})

    def write(self, record: dict[str, Any]) -> None:
        """Append one record as one line and flush it to the operating system."""
        if self._file is None:
            raise ValueError(f"the session log {self.path} is closed")
        self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._file.flush()
        if time.monotonic() - self._last_fsync >= self._fsync_interval_s:
            os.fsync(self._file.fileno())
            self._last_fsync = time.monotonic()

    def close(self) -> None:
        """Fsync and close; safe to call twice."""
        if self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None


@dataclass(frozen=True)
class SessionLog:
    """A log read back: the header, every complete step record, and the end record if written."""

    header: dict[str, Any]
    steps: list[dict[str, Any]]
    end: dict[str, Any] | None
    torn_tail: bool
    events: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """Records that are neither header, step nor end, in file order (see the module docstring)."""

    def inputs(self) -> list[UserInput]:
        """The logged inputs, in order."""
        return [user_input_from_json(step["input"]) for step in self.steps]


def read_session_log(path: Path) -> SessionLog:
    """Read a session log; a torn last line is dropped (and reported), damage elsewhere raises."""
    path = Path(path)
    if not path.is_file():
        raise UserInputError(f"no session log at {path}; pass the file `lilac teleop --log` wrote")
    lines = path.read_text(encoding="utf-8").split("\n")
    torn_tail = False
    if lines and lines[-1] == "":
        lines.pop()
    elif lines:  # the last line has no newline: written only in part when the process died
        lines.pop()
        torn_tail = True
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            raise UserInputError(f"{path} line {number} is not valid JSON; the log is damaged beyond its last line") from None
    if not records or records[0].get("type") != "header" or records[0].get("format") != LOG_FORMAT:
        raise UserInputError(f"{path} is not a lilac session log (no header line); pass a file `lilac teleop --log` wrote")
    steps = [r for r in records[1:] if r.get("type") == "step"]
    ends = [r for r in records[1:] if r.get("type") == "end"]
    events = [r for r in records[1:] if r.get("type") not in ("step", "end")]
    return SessionLog(header=records[0], steps=steps, end=ends[-1] if ends else None, torn_tail=torn_tail, events=events)
