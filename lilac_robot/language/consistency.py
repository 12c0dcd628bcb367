# Exercised by tests/test_language_reading.py
"""Does what an utterance says fit the intent the encoder matched it to? A lexical check that can
only reject.

The intent classifier (`language.intent_classifier`) decides what an utterance means; this check
does not. It compares the words (`language.reading.Reading`) with what each intent can say, and
turns an accepted match into a rejection when they disagree. A correction that moves the arm the
wrong way is worse than none, and a refused utterance leaves the control space unchanged and
tells the person it was not understood, so a false alarm costs one repetition while a miss can
cost a collision.

What an intent can say (`signature`):

| intent | directions it may name | names itself by | objects (all in one of) | motions |
| --- | --- | --- | --- | --- |
| left, right, forward, backward, up, down | its own (required) | its direction | any one task's | none |
| twist-left / twist-right | left or counterclockwise / right or clockwise (required) | those | any one task's | turning (required, or a sense of rotation) |
| lower-bowl | down | down | pick-cereal's | none |
| tilt-cup | none | - | one pour task's | pouring, turning |
| a task | up, down, forward (carrying: "pick up", "put down", "put away") | - | its own | turning; pouring for the pour tasks |

A task's objects are those it involves (`world.tasks.TASK_SPECS`), the pedestal where the task
watches it, and the marbles of the pour tasks. The rules, the first that fails is the reason:
the intent's own direction is negated ("not left" as left); something is negated but the
intent's own direction is not asserted ("I don't want it to go left" as right); two opposite
directions, unless an instruction carries a named object both ways ("pick up the bowl and lower
it onto the tray"); a direction the intent cannot name ("bump it
right" as up); a correction that names no direction of its own ("move more" as up: a correction
moves the arm one way, and only words naming that way may move it); objects no single task
involves together ("banana tray" as anything), or any object for a pure correction; a motion
the intent cannot name ("pour left" as left); a twist that names no turning.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Final

from lilac_robot.intents import CORRECTION_IDS, intent_kind
from lilac_robot.language.reading import Reading

OPPOSITE_FAMILY: Final[dict[str, str]] = {
    "left": "right", "right": "left", "forward": "backward", "backward": "forward", "up": "down", "down": "up",
    "clockwise": "counterclockwise", "counterclockwise": "clockwise",
}  # fmt: skip
_CARRYING_DIRECTIONS: Final[frozenset[str]] = frozenset({"up", "down"})
_CARRYING_WORDS: Final[frozenset[str]] = frozenset({"away"})  # "put the fruit away"
_SENSES_OF_ROTATION: Final[frozenset[str]] = frozenset({"clockwise", "counterclockwise"})
_OWN_DIRECTIONS: Final[dict[str, frozenset[str]]] = {
    **{intent: frozenset({intent}) for intent in ("left", "right", "forward", "backward", "up", "down")},
    "twist-left": frozenset({"left", "counterclockwise"}),
    "twist-right": frozenset({"right", "clockwise"}),
    "lower-bowl": frozenset({"down"}),
}


@dataclass(frozen=True)
class Signature:
    """What an utterance of one intent can say (see the module docstring's table)."""

    directions: frozenset[str]
    own: frozenset[str]
    object_sets: tuple[frozenset[str], ...]
    motions: frozenset[str]
    needs_turn: bool = False
    direction_words: frozenset[str] = frozenset()  # words allowed whatever their family


@cache
def task_objects() -> dict[str, frozenset[str]]:
    """Task id -> the objects an instruction for it may name (module docstring)."""
    from lilac_robot.world.tasks import TASK_SPECS  # MuJoCo loads with it; only needed once a match is checked

    return {
        task: frozenset(spec.involved)
        | ({"pedestal"} if spec.watches_pedestal else set())
        | ({"marbles"} if spec.target_container else set())
        for task, spec in TASK_SPECS.items()
    }


@cache
def _pour_tasks() -> tuple[str, ...]:
    from lilac_robot.world.tasks import POUR_TASK_IDS  # lazily, as in `task_objects`

    return POUR_TASK_IDS


def _tasks_of_in_between(intent: str) -> tuple[str, ...]:
    """The tasks whose objects an in-between correction may name: the bowl's, or the pours'."""
    return {"lower-bowl": ("pick-cereal",), "tilt-cup": _pour_tasks()}[intent]


def signature(intent: str) -> Signature:
    """The `Signature` of an intent id (KeyError for an unknown one)."""
    kind = intent_kind(intent)
    objects = task_objects()
    if kind == "instruction":
        motions = {"turn", "pour"} if intent in _pour_tasks() else {"turn"}
        return Signature(_CARRYING_DIRECTIONS, frozenset(), (objects[intent],), frozenset(motions), direction_words=_CARRYING_WORDS)
    if kind == "in-between":
        sets = tuple(objects[task] for task in _tasks_of_in_between(intent))
        own = _OWN_DIRECTIONS.get(intent, frozenset())
        return Signature(own, own, sets, frozenset({"pour", "turn"}) if intent == "tilt-cup" else frozenset())
    own = _OWN_DIRECTIONS[intent]
    twist = bool(own & _SENSES_OF_ROTATION)
    return Signature(own, own, (frozenset(),), frozenset({"turn"}) if twist else frozenset(), needs_turn=twist)


def inconsistency(reading: Reading, intent: str) -> str | None:
    """Why the words of `reading` cannot mean `intent` (one sentence), or None when they can."""
    sig = signature(intent)
    asserted, negated = reading.asserted, reading.negated
    own_negated = [negated[f] for f in sig.own if f in negated]
    if own_negated:
        return f"not understood: it says not to go {own_negated[0]!r}; say which way to go"
    if negated and sig.own and not sig.own & asserted.keys():
        return f"not understood: it says where not to go ({', '.join(map(repr, negated.values()))}), not which way to go; say the direction"
    if intent in CORRECTION_IDS or not reading.objects:  # "pick up the bowl and lower it" carries something both ways
        opposite = next((f for f in asserted if OPPOSITE_FAMILY[f] in asserted), None)
        if opposite is not None:
            return f"not understood: it says both {asserted[opposite]!r} and {asserted[OPPOSITE_FAMILY[opposite]]!r}; say one direction"
    foreign = [word for family, word in asserted.items() if family not in sig.directions and word not in sig.direction_words]
    if foreign:
        return f"not understood: it says {foreign[0]!r} but resembles the {intent!r} {_noun(intent)}; say it again in other words"
    if intent in CORRECTION_IDS and not sig.own & asserted.keys():
        return f"not understood: it resembles the {intent!r} corrections but names no direction; say which way to go"
    if reading.objects and not any(reading.objects <= allowed for allowed in sig.object_sets):
        if len(sig.object_sets) > 1:
            return f"not understood: it names {_the(reading.objects)}, which no one task involves together; say one request"
        return f"not understood: it names {_the(reading.objects - sig.object_sets[0])}, which the {intent!r} {_noun(intent)[:-1]} does not involve; say one request"
    foreign_motion = [word for motion, word in reading.motions.items() if motion not in sig.motions]
    if foreign_motion:
        return f"not understood: it says {foreign_motion[0]!r} but resembles the {intent!r} {_noun(intent)}; say it again in other words"
    if sig.needs_turn and "turn" not in reading.motions and not asserted.keys() & _SENSES_OF_ROTATION:
        return f"not understood: it resembles the {intent!r} corrections but names no turning; say twist, turn or rotate"
    return None


def _the(objects: frozenset[str]) -> str:
    return " and ".join(f"the {name}" for name in sorted(objects))


def _noun(intent: str) -> str:
    return {"instruction": "instructions", "correction": "corrections", "in-between": "corrections"}[intent_kind(intent)]
