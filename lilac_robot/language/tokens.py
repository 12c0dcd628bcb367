# Exercised by tests/test_language_reading.py
"""Words and clause boundaries of an utterance: the first step of `language.reading`.

The text is cut into words and clause boundaries (, ; : . ! ? dashes and ellipses): each word is
NFKC-normalised and lower-cased, hyphens inside it vanish, a negative contraction splits ("don't"
-> "do", "not"; `lexicon.CONTRACTED_NEGATIONS` for "dont" and the like), other apostrophes end the
word ("cup's" -> "cup"), and word pairs of `lexicon.JOINED_WORDS` become one word. `split_clauses` cuts
the tokens at boundaries and at the word "but".
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass
from typing import Final

from lilac_robot.language import lexicon

_TOKEN: Final[re.Pattern[str]] = re.compile(
    r"(?P<word>[^\W_]+(?:['\u2019\u02bc\-][^\W_]+)*)|(?P<boundary>-{2,}|\s-\s|[,;:.!?\u2026\u2014\u2013]+)"
)


@dataclass(frozen=True)
class Token:
    """A word (normalised, `word`) or a clause boundary (`word` None), with its span in the text."""

    word: str | None
    start: int
    end: int


def tokenize(text: str) -> list[Token]:
    """Words and clause boundaries of `text` (see the module docstring)."""
    tokens: list[Token] = []
    for found in _TOKEN.finditer(text):
        start, end = found.span()
        if found.group("boundary") is not None:
            tokens.append(Token(None, start, end))
            continue
        word = unicodedata.normalize("NFKC", found.group("word")).lower().replace("\u2019", "'").replace("\u02bc", "'").replace("-", "")
        for part in _split_contraction(word):
            tokens.append(Token(part, start, end))
    return _join_words(tokens)


def _split_contraction(word: str) -> list[str]:
    if word.endswith("n't"):
        stem = {"won't": "will", "can't": "can", "shan't": "shall"}.get(word, word[:-3])
        return [stem, "not"] if stem else ["not"]
    if word in lexicon.CONTRACTED_NEGATIONS:
        return [lexicon.CONTRACTED_NEGATIONS[word], "not"]
    return [word.split("'", 1)[0] or word]


def _join_words(tokens: list[Token]) -> list[Token]:
    joined: list[Token] = []
    for token in tokens:
        previous = joined[-1] if joined else None
        if (
            previous is not None
            and previous.word is not None
            and token.word is not None
            and (previous.word, token.word) in lexicon.JOINED_WORDS
        ):
            joined[-1] = Token(lexicon.JOINED_WORDS[(previous.word, token.word)], previous.start, token.end)
        else:
            joined.append(token)
    return joined


def split_clauses(tokens: list[Token]) -> list[list[Token]]:
    """Runs of words between boundaries (and the word "but")."""
    clauses: list[list[Token]] = [[]]
    for token in tokens:
        if token.word is None or token.word == "but":
            if clauses[-1]:
                clauses.append([])
            continue
        clauses[-1].append(token)
    return [c for c in clauses if c]
