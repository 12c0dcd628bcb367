"""Screening raw utterances before they reach the sentence encoder.

Whatever a person types or a speech recogniser returns arrives here first: empty strings,
whitespace, 10 kB pastes, binary junk, lone UTF-16 surrogates. `screen_utterance` never raises;
it returns either the cleaned text to encode or the one-sentence reason it cannot be understood.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from typing import Final

MAX_UTTERANCE_CHARS: Final[int] = 500
# Below this share of letters/digits/punctuation/spaces a string is treated as binary noise.
MIN_TEXT_SHARE: Final[float] = 0.6


@dataclass(frozen=True)
class Screened:
    """The outcome of screening: `text` to encode, or `reason` why it was refused (exactly one is set)."""

    text: str | None
    reason: str | None


def _is_texty(character: str) -> bool:
    category = unicodedata.category(character)
    return category[0] in "LNPSZ" or character in "\t\n"


def screen_utterance(raw: object) -> Screened:
    """Clean `raw` (collapse whitespace, drop control characters) or say why it is refused."""
    if not isinstance(raw, str):
        return Screened(None, f"an utterance must be text, got {type(raw).__name__}")
    # Lone surrogates cannot be tokenised; replace them (and anything else unencodable) with U+FFFD.
    text = raw.encode("utf-8", errors="replace").decode("utf-8") if _has_surrogates(raw) else raw
    if len(text) > MAX_UTTERANCE_CHARS:
        return Screened(None, f"the utterance is {len(text)} characters long; say one short sentence (at most {MAX_UTTERANCE_CHARS})")
    if not text.strip():
        return Screened(None, "the utterance is empty; say what the robot should do")
    texty = sum(_is_texty(c) for c in text)
    if texty < MIN_TEXT_SHARE * len(text) or text.count("\ufffd") > 0.3 * len(text):
        return Screened(None, "the utterance looks like binary data, not words; say what the robot should do")
    printable = "".join(c if _is_texty(c) else " " for c in text)
    cleaned = " ".join(printable.split())
    if not cleaned:
        return Screened(None, "the utterance has no words; say what the robot should do")
    return Screened(cleaned, None)


def _has_surrogates(text: str) -> bool:
    return any("\ud800" <= c <= "\udfff" for c in text)
