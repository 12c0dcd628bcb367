"""A lexical safety check: refuse a directional intent when the utterance names only the opposite direction.

The intent classifier (`language.intent_classifier`) decides what an utterance means; this guard
does not. It can only turn an accepted match into a rejection, never change the intent, and it
fires only when the words are unambiguous: the utterance contains a word naming the direction
opposite to the chosen intent and no word naming the intent's own direction. "no, more to the
right" matched to `left` is refused; "right, now go left" matched to `left` passes (both named).
A correction that moves the arm the wrong way is worse than none, and a refused utterance leaves
the control space unchanged and tells the person it was not understood, so a false alarm costs
one repetition while a miss can cost a collision.

Intents without an opposite (tasks, `tilt-cup`) are never refused. Words are matched whole, lower
case; "counter-clockwise" and "anti clockwise" count as one word.
"""

from __future__ import annotations

import re
from typing import Final

# Words that name each direction on their own.
DIRECTION_WORDS: Final[dict[str, frozenset[str]]] = {
    "left": frozenset({"left", "leftward", "leftwards"}),
    "right": frozenset({"right", "rightward", "rightwards"}),
    "forward": frozenset({"forward", "forwards", "ahead", "front", "away"}),
    "backward": frozenset({"back", "backward", "backwards"}),
    "up": frozenset({"up", "upward", "upwards", "higher", "raise", "lift"}),
    "down": frozenset({"down", "downward", "downwards", "lower", "drop"}),
    "clockwise": frozenset({"clockwise"}),
    "counterclockwise": frozenset({"counterclockwise", "anticlockwise"}),
}

# intent id -> (the directions it names, the directions opposite to it).
_INTENT_DIRECTIONS: Final[dict[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {
    "left": (("left",), ("right",)),
    "right": (("right",), ("left",)),
    "forward": (("forward",), ("backward",)),
    "backward": (("backward",), ("forward",)),
    "up": (("up",), ("down",)),
    "down": (("down",), ("up",)),
    "twist-left": (("left", "counterclockwise"), ("right", "clockwise")),
    "twist-right": (("right", "clockwise"), ("left", "counterclockwise")),
    "lower-bowl": (("down",), ("up",)),
}

_JOINED_CLOCKWISE: Final[re.Pattern[str]] = re.compile(r"\b(counter|anti)[\s-]+clockwise\b")
_WORD: Final[re.Pattern[str]] = re.compile(r"[a-z]+")


def _words_for(directions: tuple[str, ...]) -> frozenset[str]:
    return frozenset().union(*(DIRECTION_WORDS[d] for d in directions))


def opposite_direction_word(utterance: str, intent: str) -> str | None:
    """The first word of `utterance` naming the direction opposite to `intent`, if the utterance
    names no direction of `intent` itself; else None (no contradiction)."""
    directions = _INTENT_DIRECTIONS.get(intent)
    if directions is None:
        return None
    own, opposite = (_words_for(d) for d in directions)
    words = _WORD.findall(_JOINED_CLOCKWISE.sub(r"\1clockwise", utterance.lower()))
    if any(w in own for w in words):
        return None
    return next((w for w in words if w in opposite), None)
