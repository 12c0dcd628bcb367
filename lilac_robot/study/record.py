"""The study folder: the protocol, the participants, and one crash-safe record per finished step.

    STUDY/
      study.json                  {"format": "lilac-study", name, protocol_sha256, simulated, users, run}
      protocol.toml               the protocol's text (a study folder belongs to one protocol)
      .lock                       held by the one `lilac study run|simulate` writing the folder
      participants/<id>/
        participant.json          id, enrolment index, simulated?, simulated user profile, tasks, order
        <pos>-<condition>/
          practice-<n>.jsonl      session log of practice episode n, practice-<n>.json its record
          practice.json           practice over (time used, who ended it)
          trial-<task>-<scene>-<k>.jsonl   the trial's session log; .json its scored record
          questionnaire.json      the answers (and derived scores)
        aborted/                  logs of episodes a killed or interrupted study left unfinished

Crash safety. A session log is flushed every step (`teleop.log`); a step's record (.json) is
written atomically (`io.write_json_atomic`) only after its episode has ended and its log is
closed, so the record is the step's completion mark. A study killed at any moment resumes at the
first step without a record: a log left without one is moved to `aborted/` (kept, never scored)
and its episode runs again. Records are never rewritten, so no finished trial is lost or repeated.

Participants are ids only (`require_participant_id`): 1-32 letters, digits, '-' or '_', starting
with a letter or digit and holding at least one digit (P07, s-12), so no name or e-mail address is
taken for an id; nothing else about a person is stored.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from lilac_robot import __version__
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.io import write_json_atomic, write_text_atomic
from lilac_robot.study.protocol import StudyProtocol, parse_protocol, protocol_digest
from lilac_robot.study.schedule import Step, assigned_tasks, participant_schedule

STUDY_KIND: Final[str] = "study"
STUDY_FILE: Final[str] = "study.json"
PROTOCOL_FILE: Final[str] = "protocol.toml"
PARTICIPANT_FILE: Final[str] = "participant.json"
STUDY_FORMAT: Final[str] = "lilac-study"
STUDY_VERSION: Final[int] = 1
ABORTED: Final[str] = "aborted"
PARTICIPANT_ID: Final[re.Pattern[str]] = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")


def require_participant_id(value: str) -> str:
    """A participant id (module docstring); `UserInputError` for anything that is not one."""
    if not PARTICIPANT_ID.fullmatch(value) or not any(c.isdigit() for c in value):
        raise UserInputError(
            f"participant {value!r} is not an id: use 1-32 letters, digits, '-' or '_' with at least one digit "
            "(such as P07), never a name or an e-mail address"
        )
    return value


def now_iso() -> str:
    """The local time as ISO 8601 with its UTC offset, to the second."""
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object from `path`; `UserInputError` naming the file when it is not one."""
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        raise UserInputError(f"{path} is missing or not valid JSON; the study folder is damaged there") from None
    if not isinstance(value, dict):
        raise UserInputError(f"{path} does not hold a JSON object; the study folder is damaged there")
    return value


@dataclass(frozen=True)
class Participant:
    """One enrolled participant and where their records live."""

    id: str
    index: int
    simulated: bool
    profile: str | None
    folder: Path
    protocol: StudyProtocol

    @property
    def schedule(self) -> tuple[Step, ...]:
        """Every step of this participant, in order (`schedule.participant_schedule`)."""
        return participant_schedule(self.protocol, self.index)

    def record_path(self, name: str) -> Path:
        """The record of step (or practice episode) `name`."""
        return self.folder / f"{name}.json"

    def log_path(self, name: str) -> Path:
        """The session log of the episode `name`."""
        return self.folder / f"{name}.jsonl"

    def done(self, step: Step) -> bool:
        """Whether `step` has its record (module docstring: the completion mark)."""
        return self.record_path(step.name).is_file()

    def read(self, name: str) -> dict[str, Any]:
        """The record `name`."""
        return read_json(self.record_path(name))

    def write(self, name: str, record: dict[str, Any]) -> None:
        """Write the record `name` once, atomically; a second write is a bug and raises."""
        path = self.record_path(name)
        if path.exists():
            raise RuntimeError(f"{path} is already recorded; a finished step is never rewritten")
        write_json_atomic(path, record)

    def next_step(self) -> Step | None:
        """The first step without a record, or None when the participant is done."""
        return next((step for step in self.schedule if not self.done(step)), None)

    def set_aside(self, log: Path) -> Path | None:
        """Move an unfinished episode's log to `aborted/` (a new name there); returns where it went."""
        if not log.exists():
            return None
        aborted = self.folder / ABORTED
        aborted.mkdir(exist_ok=True)
        stem = log.relative_to(self.folder).with_suffix("").as_posix().replace("/", "_")
        for attempt in range(1, 10_000):
            target = aborted / f"{stem}.{attempt}.jsonl"
            if not target.exists():
                os.rename(log, target)
                return target
        raise RuntimeError(f"{aborted} holds too many aborted logs of {stem}")


class StudyFolder:
    """A study folder (module docstring). `open_for_writing` holds its lock until `close()`."""

    def __init__(self, path: Path, info: dict[str, Any], protocol: StudyProtocol, protocol_text: str) -> None:
        self.path = Path(path)
        self.info = info
        self.protocol = protocol
        self.protocol_text = protocol_text
        self._lock: int | None = None

    @property
    def simulated(self) -> bool:
        """Whether the participants are simulated users (`lilac study simulate`)."""
        return bool(self.info["simulated"])

    @classmethod
    def read(cls, path: Path) -> StudyFolder:
        """An existing study folder, read only (`lilac study report`, `status`)."""
        path = Path(path)
        if not (path / STUDY_FILE).is_file():
            raise UserInputError(f"{path} is not a study folder (no {STUDY_FILE}); give the --out folder of lilac study run or simulate")
        info = read_json(path / STUDY_FILE)
        if info.get("format") != STUDY_FORMAT:
            raise UserInputError(f"{path / STUDY_FILE} is not a lilac study record; give the --out folder of lilac study run or simulate")
        try:
            text = (path / PROTOCOL_FILE).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            raise UserInputError(f"{path / PROTOCOL_FILE} is missing or unreadable; the study folder is damaged") from None
        if protocol_digest(text) != info.get("protocol_sha256"):
            raise UserInputError(f"{path / PROTOCOL_FILE} was changed after the study began; restore it (study.json holds its SHA-256)")
        return cls(path, info, parse_protocol(text, str(path / PROTOCOL_FILE)), text)

    @classmethod
    def check_output(cls, path: Path, protocol_text: str, *, simulated: bool, users: str | None, run: Path | None) -> None:
        """Refuse, before any work, an `--out` that is neither new nor this protocol's study of the
        same kind (simulated or not), users and run."""
        path = Path(path)
        if not os.path.lexists(path):
            check_output_folder(path, STUDY_KIND, inputs=[run] if run is not None else [])
            return
        study = cls.read(path)
        if study.protocol_text != protocol_text:
            raise UserInputError(f"{path} holds a study of another protocol; resume it with its own {PROTOCOL_FILE} or choose a new --out")
        if study.simulated != simulated:
            kind = "simulated participants" if study.simulated else "people"
            raise UserInputError(f"{path} is a study of {kind}; keep simulated and real participants in separate study folders")
        if study.info.get("users") != users:
            raise UserInputError(f"{path} was simulated with --users {study.info.get('users')}; resume it with the same users")
        recorded = study.info.get("run")
        if recorded != (str(Path(run).resolve()) if run is not None else None):
            raise UserInputError(f"{path} was begun with --run {recorded}; resume it with the same run folder")

    @classmethod
    def open_for_writing(cls, path: Path, protocol_text: str, *, simulated: bool, users: str | None, run: Path | None) -> StudyFolder:
        """Create the folder (atomically) or open this protocol's existing one, and take its lock."""
        cls.check_output(path, protocol_text, simulated=simulated, users=users, run=run)
        path = Path(path)
        if not path.exists():
            info = {
                "format": STUDY_FORMAT, "version": STUDY_VERSION, "created_by": f"lilac-robot {__version__}", "created_at": now_iso(),
                "protocol_sha256": protocol_digest(protocol_text), "simulated": simulated, "users": users,
                "run": str(Path(run).resolve()) if run is not None else None,
            }  # fmt: skip
            with atomic_directory(path, STUDY_KIND, inputs=[run] if run is not None else []) as staging:
                write_text_atomic(staging / PROTOCOL_FILE, protocol_text)
                (staging / "participants").mkdir()
                write_json_atomic(staging / STUDY_FILE, info | {"name": parse_protocol(protocol_text, "the protocol").name})
        study = cls.read(path)
        lock = os.open(path / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(lock)
            raise UserInputError(
                f"another lilac study is writing {path}; wait for it to finish (one participant at a time per folder)"
            ) from None
        study._lock = lock
        return study

    def close(self) -> None:
        """Release the lock; safe to call twice."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    @contextlib.contextmanager
    def writing(self) -> Iterator[StudyFolder]:
        """`with study.writing():` closes the lock however the block ends."""
        try:
            yield self
        finally:
            self.close()

    # -- participants ----------------------------------------------------------------------------
    def participants(self) -> list[Participant]:
        """Every enrolled participant, by enrolment index."""
        folder = self.path / "participants"
        found = []
        for entry in sorted(folder.iterdir()) if folder.is_dir() else ():
            if (entry / PARTICIPANT_FILE).is_file():
                record = read_json(entry / PARTICIPANT_FILE)
                found.append(
                    Participant(
                        str(record["id"]), int(record["index"]), bool(record["simulated"]), record.get("profile"), entry, self.protocol
                    )
                )
        return sorted(found, key=lambda p: p.index)

    def participant(self, participant_id: str) -> Participant | None:
        """The enrolled participant of that id, else None."""
        return next((p for p in self.participants() if p.id == participant_id), None)

    def enrol(self, participant_id: str, profile_of: Callable[[int], str] | None = None) -> Participant:
        """The participant `participant_id`, enrolled now with the next index if new (needs the lock);
        `profile_of(index)` names a simulated participant's user profile."""
        if self._lock is None:
            raise RuntimeError("enrol needs the study folder opened for writing")
        require_participant_id(participant_id)
        existing = self.participant(participant_id)
        if existing is not None:
            return existing
        index = len(self.participants())
        profile = profile_of(index) if profile_of is not None else None
        folder = self.path / "participants" / participant_id
        schedule = participant_schedule(self.protocol, index)
        order = list(dict.fromkeys(step.condition for step in schedule))
        record = {
            "id": participant_id, "index": index, "simulated": self.simulated, "profile": profile,
            "tasks": list(assigned_tasks(self.protocol, index)), "order": order, "enrolled_at": now_iso(),
        }  # fmt: skip
        write_json_atomic(folder / PARTICIPANT_FILE, record)
        return Participant(participant_id, index, self.simulated, profile, folder, self.protocol)
