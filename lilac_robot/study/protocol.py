# Exercised by tests/test_study_design.py, tests/test_study_simulated.py
"""A study protocol: a TOML file stating the within-subjects design a study runs.

    [study]
    name = "LILAC user study"            # free text, shown to the proctor and in the report
    participants = 5                     # planned participants (the report and status count against it)
    conditions = ["lilac", "lila", "endeff"]   # methods (lilac, lila, endeff, nolang, imitation), at least one
    order = "random"                     # "random": a seeded permutation per participant;
                                         # "latin-square": a balanced (Williams) Latin square
    seed = 0                             # seeds the orders, the task assignment and the scenes
    tasks = "all"                        # the task pool: "all" or a list of task ids
    tasks_per_participant = 1            # tasks each participant does with every condition (paper: 1)
    practice_seconds = 180               # practice with each condition before its trials (0: none)
    trials_per_condition = 1             # scored trials per task and scene, with each condition
    trial_seconds = 60                   # time limit of one trial, at most the tasks' 60 s
    scenes = ["nominal"]                 # scene conditions of `lilac eval`: nominal, shifted, ...
    control_rate_hz = 10.0

    [questionnaire]                      # after each condition
    items = ["preference", "nasa-tlx", "ease", "intuitiveness", "control"]   # the default
    [[questionnaire.custom]]             # optional, any number
    key = "safety"
    label = "safety"
    prompt = "I felt safe while the robot moved."
    scale = "likert7"                    # likert7 | tlx | text

Every key is optional; the defaults are the paper's protocol (`DEFAULT_PROTOCOL`, its §4 and
Appendix B: three conditions in randomised order, 3 minutes of practice each, one task per
participant, n = 5). The scene conditions are those `lilac eval` knows
(`evaluation.plan.EVALUATION_CONDITIONS`); `ambiguous` lays out a nominal scene and asks for an
underspecified first instruction.
"""

from __future__ import annotations

import hashlib
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Final

from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS
from lilac_robot.methods import METHODS
from lilac_robot.intents import TASK_IDS
from lilac_robot.study.questionnaire import DEFAULT_ITEMS, Item, build_items, custom_item
from lilac_robot.world.tasks import TASK_SPECS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ORDERS: Final[tuple[str, ...]] = ("random", "latin-square")
MAX_PARTICIPANTS: Final[int] = 1000
MAX_TRIALS_PER_CONDITION: Final[int] = 100
MAX_PRACTICE_S: Final[float] = 3600.0
MAX_RATE_HZ: Final[float] = 100.0
MAX_SEED: Final[int] = 2**32 - 1
TRIAL_LIMIT_S: Final[float] = min(spec.time_limit_s for spec in TASK_SPECS.values())
DEFAULT_PROTOCOL: Final[str] = "default"
"""The PROTOCOL argument naming the packaged paper protocol (`study/default_protocol.toml`)."""

STUDY_KEYS: Final[tuple[str, ...]] = (
    "name", "participants", "conditions", "order", "seed", "tasks", "tasks_per_participant", "practice_seconds",
    "trials_per_condition", "trial_seconds", "scenes", "control_rate_hz",
)  # fmt: skip


@dataclass(frozen=True)
class StudyProtocol:
    """A validated protocol (module docstring); times in seconds, the rate in Hz."""

    name: str
    participants: int
    conditions: tuple[str, ...]
    order: str
    seed: int
    tasks: tuple[str, ...]
    tasks_per_participant: int
    practice_s: float
    trials_per_condition: int
    trial_s: float
    scenes: tuple[str, ...]
    control_rate_hz: float
    questionnaire: tuple[Item, ...]

    @property
    def trials_per_participant(self) -> int:
        """Scored trials one participant does: conditions x tasks x scenes x trials."""
        return len(self.conditions) * self.tasks_per_participant * len(self.scenes) * self.trials_per_condition


def _whole(study: Mapping[str, Any], key: str, default: int, low: int, high: int, where: str) -> int:
    value = study.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise UserInputError(f"{where}: [study] {key} must be a whole number from {low} to {high}, got {value!r}")
    return value


def _seconds(study: Mapping[str, Any], key: str, default: float, where: str, *, high: float, zero_allowed: bool) -> float:
    value = study.get(key, default)
    low = "0" if zero_allowed else "more than 0"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UserInputError(f"{where}: [study] {key} must be a number of seconds, got {value!r}")
    if value < 0 or (value == 0 and not zero_allowed) or value > high:
        raise UserInputError(f"{where}: [study] {key} must be from {low} to {high:g} seconds, got {value!r}")
    return float(value)


def _names(study: Mapping[str, Any], key: str, default: list[str], allowed: tuple[str, ...], what: str, where: str) -> tuple[str, ...]:
    value = study.get(key, default)
    if not isinstance(value, list) or not value:
        raise UserInputError(f"{where}: [study] {key} must be a non-empty list of {what}s from {', '.join(allowed)}")
    unknown = [v for v in value if v not in allowed]
    if unknown:
        raise UserInputError(f"{where}: [study] {key} holds the unknown {what} {unknown[0]!r}; choose from {', '.join(allowed)}")
    if len(set(value)) != len(value):
        raise UserInputError(f"{where}: [study] {key} lists a {what} twice; list each once")
    return tuple(value)


def _questionnaire(document: Mapping[str, Any], where: str) -> tuple[Item, ...]:
    table = document.get("questionnaire", {})
    if not isinstance(table, dict):
        raise UserInputError(f"{where}: [questionnaire] must be a table")
    unknown = sorted(set(table) - {"items", "custom"})
    if unknown:
        raise UserInputError(f"{where}: [questionnaire] has the unknown key {unknown[0]!r}; it takes items and custom")
    names = table.get("items", list(DEFAULT_ITEMS))
    custom = table.get("custom", [])
    if not isinstance(names, list) or not isinstance(custom, list) or not all(isinstance(c, dict) for c in custom):
        raise UserInputError(
            f"{where}: [questionnaire] items must be a list of item names and custom a list of [[questionnaire.custom]] tables"
        )
    items = build_items(names, [custom_item(c, where) for c in custom], where)
    if not items:
        raise UserInputError(
            f"{where}: the questionnaire has no items; list at least one in [questionnaire] items or [[questionnaire.custom]]"
        )
    return items


def parse_protocol(text: str, where: str) -> StudyProtocol:
    """Validate protocol TOML (module docstring); one `UserInputError` sentence for the first problem."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise UserInputError(f"{where} is not valid TOML ({error}); see docs/cli.md for the study protocol format") from None
    unknown = sorted(set(document) - {"study", "questionnaire"})
    if unknown:
        raise UserInputError(f"{where} has the unknown table [{unknown[0]}]; a protocol has [study] and [questionnaire]")
    study = document.get("study", {})
    if not isinstance(study, dict):
        raise UserInputError(f"{where}: [study] must be a table")
    unknown = sorted(set(study) - set(STUDY_KEYS))
    if unknown:
        raise UserInputError(f"{where}: [study] has the unknown key {unknown[0]!r}; allowed: {', '.join(STUDY_KEYS)}")
    name = study.get("name", "user study")
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise UserInputError(f"{where}: [study] name must be text of 1-200 characters")
    order = study.get("order", "random")
    if order not in ORDERS:
        raise UserInputError(f"{where}: [study] order must be one of {', '.join(ORDERS)}, got {order!r}")
    tasks = TASK_IDS if study.get("tasks", "all") == "all" else _names(study, "tasks", [], TASK_IDS, "task", where)
    rate = study.get("control_rate_hz", 10.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate <= MAX_RATE_HZ:
        raise UserInputError(f"{where}: [study] control_rate_hz must be a number in (0, {MAX_RATE_HZ:g}] Hz, got {rate!r}")
    return StudyProtocol(
        name=name.strip(),
        participants=_whole(study, "participants", 5, 1, MAX_PARTICIPANTS, where),
        conditions=_names(study, "conditions", ["lilac", "lila", "endeff"], METHODS, "method", where),
        order=order,
        seed=_whole(study, "seed", 0, 0, MAX_SEED, where),
        tasks=tasks,
        tasks_per_participant=_whole(study, "tasks_per_participant", 1, 1, len(tasks), where),
        practice_s=_seconds(study, "practice_seconds", 180.0, where, high=MAX_PRACTICE_S, zero_allowed=True),
        trials_per_condition=_whole(study, "trials_per_condition", 1, 1, MAX_TRIALS_PER_CONDITION, where),
        trial_s=_seconds(study, "trial_seconds", TRIAL_LIMIT_S, where, high=TRIAL_LIMIT_S, zero_allowed=False),
        scenes=_names(study, "scenes", ["nominal"], EVALUATION_CONDITIONS, "scene condition", where),
        control_rate_hz=float(rate),
        questionnaire=_questionnaire(document, where),
    )


def default_protocol_text() -> str:
    """The packaged paper protocol (`lilac_robot/study/default_protocol.toml`)."""
    return resources.files("lilac_robot.study").joinpath("default_protocol.toml").read_text(encoding="utf-8")


def load_protocol(path: Path | str) -> tuple[StudyProtocol, str]:
    """(the validated protocol, its text) from a TOML file, or the packaged one for `DEFAULT_PROTOCOL`."""
    if str(path) == DEFAULT_PROTOCOL:
        text = default_protocol_text()
        return parse_protocol(text, "the default protocol"), text
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        raise UserInputError(f"{path} cannot be read as a UTF-8 text file; give a study protocol TOML file (or 'default')") from None
    return parse_protocol(text, str(path)), text


def protocol_digest(text: str) -> str:
    """SHA-256 of the protocol text: a study folder belongs to exactly one protocol."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
