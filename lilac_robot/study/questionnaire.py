# Exercised by tests/test_study_design.py, tests/test_study_simulated.py
"""The questionnaire a participant fills in after each condition: its items, scales and scores.

Scales (`Item.scale`):

    likert7   agreement with a statement, a whole number 1..7 (1 strongly disagree, 7 strongly agree)
    tlx       a NASA-TLX subscale, 0..100 in steps of 5 (0 very low, 100 very high; for performance
              0 is perfect and 100 failure, so on every subscale lower means less workload)
    text      free text, optional, at most `MAX_TEXT_CHARS` characters

Built-in items (`BUILTIN_ITEMS`; a protocol names them in `[questionnaire] items`):

    preference      likert7  "I would prefer this control mode for this task." The paper reports
                             subjective preference (its Fig. 4, right) without giving the wording;
                             this is a per-condition agreement item so that conditions compare paired.
    nasa-tlx        the six raw NASA-TLX subscales tlx-mental, tlx-physical, tlx-temporal,
                    tlx-performance, tlx-effort, tlx-frustration (Hart & Staveland 1988; "raw"
                    TLX: no pairwise weighting). Their unweighted mean is the score `raw-tlx`.
    ease            likert7  "The task was easy to do with this control mode."
    intuitiveness   likert7  "This control mode was intuitive to use."
    control         likert7  "I felt in control of the robot."

Custom items come from `[[questionnaire.custom]]` tables (key, prompt, scale, optional label).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

from lilac_robot.errors import UserInputError

SCALES: Final[tuple[str, ...]] = ("likert7", "tlx", "text")
LIKERT_POINTS: Final[tuple[int, ...]] = tuple(range(1, 8))
TLX_LOW, TLX_HIGH, TLX_STEP = 0.0, 100.0, 5.0
MAX_TEXT_CHARS: Final[int] = 2000
RAW_TLX: Final[str] = "raw-tlx"
KEY_PATTERN: Final[re.Pattern[str]] = re.compile(r"[a-z][a-z0-9-]{0,31}")


@dataclass(frozen=True)
class Item:
    """One questionnaire item: `key` names its answer, `label` is the short name on the form and in
    figures, `prompt` the statement or question the participant answers, `scale` one of `SCALES`."""

    key: str
    label: str
    prompt: str
    scale: str

    @property
    def required(self) -> bool:
        """Rating items must be answered; free text may stay empty."""
        return self.scale != "text"


def _likert(key: str, label: str, statement: str) -> Item:
    return Item(key, label, f"{statement} (1: strongly disagree, 7: strongly agree)", "likert7")


def _tlx(key: str, label: str, question: str, low: str = "very low", high: str = "very high") -> Item:
    return Item(key, label, f"{question} (0: {low}, 100: {high})", "tlx")


NASA_TLX: Final[tuple[Item, ...]] = (
    _tlx("tlx-mental", "mental demand", "How mentally demanding was the task?"),
    _tlx("tlx-physical", "physical demand", "How physically demanding was the task?"),
    _tlx("tlx-temporal", "temporal demand", "How hurried or rushed was the pace of the task?"),
    _tlx("tlx-performance", "performance", "How successful were you in accomplishing what you were asked to do?", "perfect", "failure"),
    _tlx("tlx-effort", "effort", "How hard did you have to work to accomplish your level of performance?"),
    _tlx("tlx-frustration", "frustration", "How insecure, discouraged, irritated, stressed and annoyed were you?"),
)
BUILTIN_ITEMS: Final[dict[str, tuple[Item, ...]]] = {
    "preference": (_likert("preference", "preference", "I would prefer this control mode for this task."),),
    "nasa-tlx": NASA_TLX,
    "ease": (_likert("ease", "ease", "The task was easy to do with this control mode."),),
    "intuitiveness": (_likert("intuitiveness", "intuitiveness", "This control mode was intuitive to use."),),
    "control": (_likert("control", "feeling of control", "I felt in control of the robot."),),
}
DEFAULT_ITEMS: Final[tuple[str, ...]] = ("preference", "nasa-tlx", "ease", "intuitiveness", "control")
TLX_KEYS: Final[tuple[str, ...]] = tuple(item.key for item in NASA_TLX)


def custom_item(table: Mapping[str, Any], where: str) -> Item:
    """An item from a `[[questionnaire.custom]]` table; `UserInputError` naming the problem."""
    unknown = sorted(set(table) - {"key", "label", "prompt", "scale"})
    if unknown:
        raise UserInputError(
            f"{where}: a [[questionnaire.custom]] item has the unknown key {unknown[0]!r}; it takes key, label, prompt and scale"
        )
    key, prompt, scale = table.get("key"), table.get("prompt"), table.get("scale", "likert7")
    if not isinstance(key, str) or not KEY_PATTERN.fullmatch(key):
        raise UserInputError(
            f"{where}: a custom questionnaire key must be 1-32 lower-case letters, digits or '-' starting with a letter, got {key!r}"
        )
    if not isinstance(prompt, str) or not prompt.strip() or len(prompt) > 500:
        raise UserInputError(f"{where}: the custom questionnaire item {key!r} needs a prompt of 1-500 characters")
    if scale not in SCALES:
        raise UserInputError(f"{where}: the custom questionnaire item {key!r} has the scale {scale!r}; choose one of {', '.join(SCALES)}")
    label = table.get("label", key)
    if not isinstance(label, str) or not label.strip() or len(label) > 40:
        raise UserInputError(f"{where}: the custom questionnaire item {key!r} needs a label of 1-40 characters")
    return Item(key, label, prompt.strip(), scale)


def build_items(names: Sequence[Any], custom: Sequence[Item], where: str) -> tuple[Item, ...]:
    """The built-ins `names` (in order) then the `custom` items; refuses unknown names and duplicate keys."""
    items: list[Item] = []
    for name in names:
        if name not in BUILTIN_ITEMS:
            raise UserInputError(
                f"{where}: [questionnaire] items holds {name!r}; choose from {', '.join(BUILTIN_ITEMS)} (or add a [[questionnaire.custom]] item)"
            )
        items.extend(BUILTIN_ITEMS[name])
    items.extend(custom)
    keys = [item.key for item in items]
    twice = sorted({key for key in keys if keys.count(key) > 1} | ({RAW_TLX} & set(keys)))
    if twice:
        raise UserInputError(
            f"{where}: the questionnaire key {twice[0]!r} is used twice (or is the reserved score {RAW_TLX!r}); give every item its own key"
        )
    return tuple(items)


def _rating(item: Item, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise UserInputError(f"the answer to {item.key!r} is {value!r}, not a number") from None
    if not math.isfinite(number):
        raise UserInputError(f"the answer to {item.key!r} is {value!r}, not a finite number")
    return number


def coerce_answer(item: Item, value: Any) -> int | float | str:
    """The stored form of one answer: an int 1..7 (likert7), a multiple of 5 in 0..100 (tlx,
    rounded to the nearest step as the scale's 21 marks), a stripped string (text)."""
    if item.scale == "text":
        text = "" if value is None else str(value).strip()
        if len(text) > MAX_TEXT_CHARS:
            raise UserInputError(f"the answer to {item.key!r} is longer than {MAX_TEXT_CHARS} characters")
        return text
    number = _rating(item, value)
    if item.scale == "likert7":
        if number not in LIKERT_POINTS:
            raise UserInputError(f"the answer to {item.key!r} is {value!r}; a 7-point item takes a whole number from 1 to 7")
        return int(number)
    if not TLX_LOW <= number <= TLX_HIGH:
        raise UserInputError(f"the answer to {item.key!r} is {value!r}; a NASA-TLX subscale takes 0 to 100")
    return TLX_STEP * round(number / TLX_STEP)


def coerce_answers(items: Sequence[Item], raw: Mapping[str, Any]) -> dict[str, int | float | str]:
    """Every item's stored answer from `raw` {key: value}; a missing required answer or an
    unexpected key is a `UserInputError`."""
    unknown = sorted(set(raw) - {item.key for item in items})
    if unknown:
        raise UserInputError(f"the questionnaire has no item {unknown[0]!r}")
    answers: dict[str, int | float | str] = {}
    for item in items:
        if item.key not in raw or (item.required and raw[item.key] in (None, "")):
            if item.required:
                raise UserInputError(f"the questionnaire item {item.key!r} was not answered")
            answers[item.key] = ""
            continue
        answers[item.key] = coerce_answer(item, raw[item.key])
    return answers


def scores(answers: Mapping[str, Any]) -> dict[str, float]:
    """Derived scores: `raw-tlx`, the unweighted mean of the six subscales, when all six were asked."""
    if all(key in answers for key in TLX_KEYS):
        return {RAW_TLX: float(sum(float(answers[key]) for key in TLX_KEYS) / len(TLX_KEYS))}
    return {}
