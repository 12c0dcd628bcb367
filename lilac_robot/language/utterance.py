# Exercised by tests/test_language_index_and_gates.py, tests/test_language_reading.py
"""Screening raw utterances before anything reads them.

Whatever a person types or a speech recogniser returns arrives here first: empty strings,
whitespace, 10 kB pastes, binary junk, bytes that are not UTF-8 and bidirectional controls.
`screen_utterance` never raises; it returns either the cleaned text to read or the one-sentence
reason it cannot be understood, and `printable(raw)` is the raw text made safe to print and log.

Bytes that are not UTF-8 arrive as lone surrogates (Python decodes command-line arguments and
lenient streams with "surrogateescape") or as U+FFFD (decoded with "replace"); format characters
(Unicode category Cf: the bidirectional embeddings, overrides and isolates U+202A-U+202E and
U+2066-U+2069, the marks U+200E/U+200F/U+061C, zero-width spaces and joiners) change how text is
shown without being words. Both are removed, so "le\\u202eft" reads, encodes and prints as the
"left" it is, never as something displayed differently; when undecodable bytes are more than
30 % of the characters the utterance is refused as binary. Other control characters become spaces.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from typing import Final

MAX_UTTERANCE_CHARS: Final[int] = 500
# Below this share of letters/digits/punctuation/spaces a string is treated as binary noise.
MIN_TEXT_SHARE: Final[float] = 0.6
MAX_UNDECODABLE_SHARE: Final[float] = 0.3
REPLACEMENT_CHARACTER: Final[str] = "\ufffd"


@dataclass(frozen=True)
class Screened:
    """The outcome of screening: `text` to read, or `reason` why it was refused (exactly one is set)."""

    text: str | None
    reason: str | None


def _is_texty(character: str) -> bool:
    category = unicodedata.category(character)
    return category[0] in "LNPSZ" or character in "\t\n"


def _is_undecodable(character: str) -> bool:
    """A byte that was not UTF-8: a lone surrogate (surrogateescape) or U+FFFD (errors="replace")."""
    return "\ud800" <= character <= "\udfff" or character == REPLACEMENT_CHARACTER


def _is_invisible(character: str) -> bool:
    """An undecodable byte or a format character (bidi controls, zero widths)."""
    return _is_undecodable(character) or unicodedata.category(character) == "Cf"


def printable(raw: object) -> str:
    """`raw` as valid, plainly displayed text: undecodable bytes and format characters removed
    (non-strings as their repr); safe to print as UTF-8 and to show a person."""
    text = raw if isinstance(raw, str) else repr(raw)
    return "".join(c for c in text if not _is_invisible(c))


def screen_utterance(raw: object) -> Screened:
    """Clean `raw` (drop undecodable bytes and format characters, collapse whitespace, control
    characters to spaces) or say why it is refused."""
    if not isinstance(raw, str):
        return Screened(None, f"an utterance must be text, got {type(raw).__name__}")
    if len(raw) > MAX_UTTERANCE_CHARS:
        return Screened(None, f"the utterance is {len(raw)} characters long; say one short sentence (at most {MAX_UTTERANCE_CHARS})")
    if sum(_is_undecodable(c) for c in raw) > MAX_UNDECODABLE_SHARE * len(raw):
        return Screened(None, "the utterance looks like binary data, not words; say what the robot should do")
    text = printable(raw)
    if not text.strip():
        return Screened(None, "the utterance is empty; say what the robot should do")
    texty = sum(_is_texty(c) for c in text)
    if texty < MIN_TEXT_SHARE * len(text):
        return Screened(None, "the utterance looks like binary data, not words; say what the robot should do")
    cleaned = " ".join("".join(c if _is_texty(c) else " " for c in text).split())
    if not cleaned:
        return Screened(None, "the utterance has no words; say what the robot should do")
    return Screened(cleaned, None)
