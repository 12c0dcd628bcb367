# Exercised by tests/test_users_decisions.py, tests/test_users_simulated.py
"""The evaluation vocabulary: what simulated users say, kept apart from the training annotations.

File format (JSON object), e.g. `lilac_robot/users/vocabulary.json`:

    {"<intent id>": ["phrasing", ...], ...,
     "ambiguous": {"<task id>": ["underspecified first utterance", ...], ...}}

Intent ids are those of `lilac_robot.intents`. Every task id and every pure correction id must have
at least one phrasing (a simulated user may need any of them); in-between ids are optional.
"ambiguous" is needed only for the `ambiguous` evaluation condition (see `require_ambiguous`).
`stop` is no intent a vocabulary may hold, and no phrasing may read as a stop, a negation or a
retraction (`language.reading`): a simulated user says stop only where a rule of its own says so,
and every phrasing it speaks asks for something.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lilac_robot.errors import UserInputError
from lilac_robot.intents import CORRECTION_IDS, INTENT_IDS, STOP_INTENT, TASK_IDS
from lilac_robot.language.reading import read_utterance
from lilac_robot.language.utterance import screen_utterance

DEFAULT_VOCABULARY_PATH = Path(__file__).with_name("vocabulary.json")
AMBIGUOUS_KEY = "ambiguous"


@dataclass(frozen=True)
class Vocabulary:
    """Phrasings per intent id, and underspecified first utterances per task id."""

    phrasings: dict[str, tuple[str, ...]]
    ambiguous: dict[str, tuple[str, ...]]


def _phrase_list(value: object, where: str, source: Path) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise UserInputError(f"{source}: {where} must be a non-empty list of phrasings; fix the vocabulary file")
    if not all(isinstance(text, str) and text.strip() for text in value):
        raise UserInputError(f"{source}: every phrasing of {where} must be a non-empty string; fix the vocabulary file")
    for text in value:
        why = _why_no_request(text)
        if why is not None:
            raise UserInputError(
                f"{source}: the phrasing {text!r} of {where} is no request a simulated user may say ({why}); fix the vocabulary file"
            )
    return tuple(text.strip() for text in value)


def _why_no_request(text: str) -> str | None:
    """Why the parser would not take `text` as a request (a stop, a negation, ...), or None."""
    screened = screen_utterance(text)
    if screened.text is None:
        return screened.reason
    reading = read_utterance(screened.text)
    return "it reads as a stop" if reading.stop else reading.refusal


def load_vocabulary(path: Path | None = None) -> Vocabulary:
    """Read and validate a vocabulary file (default: the one shipped with the package).

    Raises `UserInputError` (one sentence naming the file and the problem) for a missing or
    unreadable file, invalid JSON, unknown intent ids, empty phrase lists or missing intents.
    """
    source = Path(path) if path is not None else DEFAULT_VOCABULARY_PATH
    try:
        raw = json.loads(source.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserInputError(f"vocabulary file {source} does not exist; pass --vocab with an existing JSON file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise UserInputError(f"cannot read vocabulary file {source} ({error}); pass --vocab with a readable UTF-8 JSON file") from None
    except json.JSONDecodeError as error:
        raise UserInputError(f"vocabulary file {source} is not valid JSON ({error.msg}, line {error.lineno}); fix it") from None
    if not isinstance(raw, dict):
        raise UserInputError(f"vocabulary file {source} must hold a JSON object mapping intent ids to lists of phrasings")
    if STOP_INTENT in raw:
        raise UserInputError(
            f"{source}: {STOP_INTENT!r} is not an intent a simulated user speaks from a vocabulary (a stop is decided by its rules); remove it"
        )
    unknown = [key for key in raw if key not in INTENT_IDS and key != AMBIGUOUS_KEY]
    if unknown:
        raise UserInputError(f"{source}: unknown intent id {unknown[0]!r}; valid keys are {', '.join(INTENT_IDS)} and {AMBIGUOUS_KEY!r}")
    phrasings = {intent: _phrase_list(value, repr(intent), source) for intent, value in raw.items() if intent != AMBIGUOUS_KEY}
    missing = [intent for intent in TASK_IDS + CORRECTION_IDS if intent not in phrasings]
    if missing:
        raise UserInputError(f"{source}: no phrasings for intent {missing[0]!r}; every task and correction id needs at least one")
    ambiguous_raw = raw.get(AMBIGUOUS_KEY, {})
    if not isinstance(ambiguous_raw, dict):
        raise UserInputError(f"{source}: {AMBIGUOUS_KEY!r} must map task ids to lists of underspecified utterances")
    bad_tasks = [task for task in ambiguous_raw if task not in TASK_IDS]
    if bad_tasks:
        raise UserInputError(f"{source}: {AMBIGUOUS_KEY!r} names unknown task {bad_tasks[0]!r}; valid: {', '.join(TASK_IDS)}")
    ambiguous = {task: _phrase_list(value, f"{AMBIGUOUS_KEY}[{task!r}]", source) for task, value in ambiguous_raw.items()}
    return Vocabulary(phrasings=phrasings, ambiguous=ambiguous)


def require_ambiguous(vocabulary: Vocabulary, tasks: tuple[str, ...], source: Path | None) -> None:
    """Raise `UserInputError` unless `vocabulary` has ambiguous first utterances for every task."""
    missing = [task for task in tasks if not vocabulary.ambiguous.get(task)]
    if missing:
        raise UserInputError(
            f"vocabulary {source or DEFAULT_VOCABULARY_PATH} has no {AMBIGUOUS_KEY!r} utterances for task {missing[0]!r}; "
            "add them or leave out --condition ambiguous"
        )
