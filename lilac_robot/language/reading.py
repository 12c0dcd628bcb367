"""Reading an utterance before it is encoded: does it stop the arm, what does it take back, what
does it negate, and what is left to act on.

The sentence encoder maps "not left" next to "left" and "stop moving" next to "keep moving"; it
cannot be trusted with what must never move the arm. `read_utterance` decides these from the
words alone, deterministically, by the rules below (word classes: `language.lexicon`).

Words. The text is lower-cased (after NFKC normalisation: "ＳＴＯＰ" is "stop") and cut into words and clause boundaries (, ; : . ! ? dashes
and ellipses; also the word "but"). Hyphens inside words vanish, negative contractions split
("don't" -> "do not", "dont" too), other apostrophes end the word ("cup's" -> "cup"). A word
names a direction family (`lexicon.DIRECTION_WORDS`) unless its neighbours say otherwise ("all
right", "right there", "back up" is backward only, "in front of"); a landmark names one through
its preposition ("away from me" forward, "closer to me" backward, `lexicon.LANDMARK_DIRECTIONS`).

Stop (`Reading.stop`), checked over the whole utterance, wins over anything else in it:
  1. a stop word ("stop", "halt", "freeze", "emergency", "enough", ...) unless an imperative
     negates it ("don't stop", "never stop", "without stopping"; but "it won't stop" stops);
  2. a stop phrase ("slow down", "too fast", "no more", "be still", ...);
  3. a stillness verb with its complement ("hold still", "stay put", "keep it there", "hold it"
     at the end of a clause);
  4. a negated motion word with nothing it goes towards in the rest of its clause ("don't move",
     "never go anywhere"; but "don't move it down" is a negated direction, see below);
  5. an utterance that ends in a self-repair marker with nothing after it ("wait", "no!",
     "hold on", "left, sorry"): it takes back what it said and asks for nothing else.

Self-repair. A repair marker ("no wait", "I mean", "sorry", "actually", "or rather", "scratch
that", a bare "no", ... `lexicon.REPAIR_MARKERS`) replaces everything before it with what follows
it, so only the part after the last marker that has words before it is read on: "left, no wait,
right" -> "right", "to the right, I mean left" -> "left", "up -- sorry, down" -> "down". Leading
markers with nothing before them are dropped, except "no", which stays: "no, further left" is how
corrections are phrased (and are trained).

Negation. "not", "never", "without", "rather than", "instead of", "no longer", and "no" when the
next word is a direction, an amount or a motion ("no further up"; otherwise "no" is a discourse
marker: "no, to the left", "no no, more left") negate from where they stand to the end of their
clause ("without" only up to the next "and" or "then": "hold the cup over the mug without bumping
it and pour"). A clause whose first word after fillers (`lexicon.FILLERS`: "please", "you", "do",
...) is a negator is a negated clause and is dropped from the request ("not left, right" ->
"right"; "please don't lower it" -> nothing). A clause that names a direction and then negates
one with a bare "no" ("left no right": a repair missing its comma, or "left, not right"?) is
ambiguous and refused.

One request. A request says each content word (`lexicon.CONTENT_WORDS`: directions, objects,
verbs of motion; inflections count as the same word: "pours", "pouring") once; one that repeats
one ("put tray put up banana") is a bag of words, not a request, and is refused; so is one with
more verbs (`lexicon.VERBS`) than one plus the words and clause breaks joining them
(`lexicon.CONNECTIVES`: "grab the cup and pour" has two verbs and one join; "tip pour" has none;
after a determiner or "little" a verb is a noun: "grip the edge of the bowl", "a little twist").

What is left (`Reading.request`) is the text the encoder sees: the cleaned utterance itself when
nothing was cut or dropped (so trained phrasings meet their own exemplars), else the remaining
clauses joined by ", ". With it come the directions it asserts, the directions negated anywhere
after the last repair, the scene objects and the kinds of motion (pouring, turning) it names,
which `language.consistency` checks against the intent the encoder matched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Final

from lilac_robot.language import lexicon
from lilac_robot.language.tokens import Token, split_clauses, tokenize
from lilac_robot.language.utterance import screen_utterance

_WITHOUT_SCOPE_ENDS: Final[frozenset[str]] = frozenset({"and", "then"})
_STILL_SKIPPABLE: Final[frozenset[str]] = frozenset({"it", "that", "yourself", "your", "right", "just"})
_MOTION_SKIPPABLE: Final[frozenset[str]] = frozenset({"ever", "even", "you", "to", "do", "please", "just"})
_NEGATED_STOP_BEFORE: Final[frozenset[str]] = frozenset({"not", "never", "without", "no"})
_MOTION_NEGATORS: Final[frozenset[str]] = frozenset({"not", "never"})


@dataclass(frozen=True)
class Reading:
    """What the words of one utterance say (see the module docstring).

    Attributes:
        text: the utterance read.
        stop: it asks the arm to stop.
        request: the text to encode; None when nothing is left to act on (a stop, or see `refusal`).
        refusal: why there is nothing to act on (not a stop), one sentence for the person.
        asserted: direction family -> the word naming it, in the request outside any negation.
        negated: direction family -> the word naming it under a negation (after the last repair).
        objects: the scene objects the request names (`world.objects` names, and "marbles").
        motions: kind of motion ("pour", "turn") -> the verb naming it in the request.
    """

    text: str
    stop: bool = False
    request: str | None = None
    refusal: str | None = None
    asserted: dict[str, str] = field(default_factory=dict)
    negated: dict[str, str] = field(default_factory=dict)
    objects: frozenset[str] = frozenset()
    motions: dict[str, str] = field(default_factory=dict)


def read_utterance(text: str) -> Reading:
    """The `Reading` of a cleaned utterance (`language.utterance.screen_utterance`); never raises."""
    words = _Words(tokenize(text))
    if words.says_stop():
        return Reading(text, stop=True)
    segment, cut = words.after_last_repair()
    clauses = [clause for clause in split_clauses(segment) if any(t.word not in lexicon.FILLERS for t in clause)]
    kept: list[list[Token]] = []
    positive: list[Token] = []
    asserted: dict[str, str] = {}
    negated: dict[str, str] = {}
    for clause in clauses:
        scoped = _negation_scope(clause)
        clause_asserted = {family: t.word for t, neg in zip(clause, scoped) if not neg and (family := words.direction(t))}
        clause_negated = {family: t.word for t, neg in zip(clause, scoped) if neg and (family := words.direction(t))}
        for family, word in clause_negated.items():
            negated.setdefault(family, word)  # type: ignore[arg-type]
        if _is_negated_clause(clause, scoped):
            continue
        if clause_asserted and clause_negated and _bare_no_after_a_direction(clause, words):
            first_asserted, first_negated = next(iter(clause_asserted.values())), next(iter(clause_negated.values()))
            return Reading(
                text,
                refusal=f'not understood: {first_asserted!r} then "no {first_negated}" could take {first_asserted!r} back or keep it; say the one direction to go',
                negated=negated,
            )
        for family, word in clause_asserted.items():
            asserted.setdefault(family, word)  # type: ignore[arg-type]
        kept.append(clause)
        positive.extend(t for t, neg in zip(clause, scoped) if not neg)
    refusal = _nothing_left(negated) if not kept else _not_one_request(kept)
    if refusal is not None:
        return Reading(text, refusal=refusal, negated=negated)
    request = ", ".join(text[c[0].start : c[-1].end] for c in kept) if cut or len(kept) < len(clauses) else text
    return Reading(text, request=request, asserted=asserted, negated=negated, objects=_objects(positive), motions=_motions(positive))


def _not_one_request(kept: list[list[Token]]) -> str | None:
    """Why the kept clauses are a bag of words rather than one request (module docstring), or None."""
    said = [_stem(t.word) for clause in kept for t in clause if t.word is not None and t.word in lexicon.CONTENT_WORDS]
    repeated = next((word for i, word in enumerate(said) if word in said[:i]), None)
    if repeated is not None:
        return f"not understood: it says {repeated!r} more than once, like a list of words rather than one request; say it as one sentence"
    kept_words = [t.word for clause in kept for t in clause]
    verbs = [w for w, before in zip(kept_words, [None, *kept_words]) if _is_verb(w, before)]  # type: ignore[arg-type]
    joins = sum(w in lexicon.CONNECTIVES for w in kept_words) + len(kept) - 1
    if len(verbs) > joins + 1:
        return f"not understood: {', '.join(map(repr, verbs))} are not joined into one request; say it as one sentence"
    return None


def _is_verb(word: str, before: str | None) -> bool:
    """A verb of `lexicon.VERBS` (any inflection), unless a determiner makes it a noun ("the edge", "a twist")."""
    return (word in lexicon.VERBS or _stem(word) in lexicon.CARRY_VERBS) and before not in lexicon.NOUN_MARKERS


def _stem(word: str) -> str:
    """A rough stem, enough to tell "pours" and "pouring" are "pour" said twice: a suffix ing, ed,
    es, s, wards or ward dropped (when two letters remain), and a doubled last letter undone."""
    for suffix in ("wards", "ward", "ing", "ed", "es", "s"):
        if word.endswith(suffix) and len(word) - len(suffix) >= 2:
            stem = word[: -len(suffix)]
            return stem[:-1] if len(stem) > 2 and stem[-1] == stem[-2] else stem
    return word


def _nothing_left(negated: dict[str, str]) -> str:
    if negated:
        named = ", ".join(repr(word) for word in negated.values())
        return f'not understood: it only says where not to go (not {named}); say which way to go, or "stop"'
    return 'not understood: it only says what not to do; say what the robot should do, or "stop"'


class _Words:
    """The token list with the look-ups the rules need (direction of a word in its context, markers)."""

    def __init__(self, tokens: list[Token]) -> None:
        self.tokens = tokens
        self._directions = {id(t): self._direction_in_context(i) for i, t in enumerate(tokens) if t.word is not None}

    def word(self, i: int) -> str | None:
        """The word at token i; None for a boundary or past either end."""
        return self.tokens[i].word if 0 <= i < len(self.tokens) else None

    def direction(self, token: Token) -> str | None:
        """The direction family a word token names where it stands, if any."""
        return self._directions.get(id(token))

    def _direction_in_context(self, i: int) -> str | None:
        word = self.word(i)
        if word in lexicon.LANDMARK_DIRECTIONS:
            before = self.word(i - 2) if self.word(i - 1) in lexicon.DETERMINERS - {"my"} else self.word(i - 1)
            return lexicon.LANDMARK_DIRECTIONS[word].get(before or "")
        family = lexicon.DIRECTION_OF_WORD.get(word or "")
        if family is None:
            return None
        before, after = self.word(i - 1), self.word(i + 1)
        if word == "right" and (before in lexicon.RIGHT_NOT_A_DIRECTION_AFTER or after in lexicon.RIGHT_NOT_A_DIRECTION_BEFORE):
            return None
        if word == "up" and before == "back":  # "back up" is backward
            return None
        if word == "front" and before == "in" and after == "of":
            return None
        return family

    # -- stop ------------------------------------------------------------------------------
    def says_stop(self) -> bool:
        """Rules 1-5 of the module docstring."""
        for i, token in enumerate(self.tokens):
            word = token.word
            if word is None:
                continue
            if word in lexicon.STOP_WORDS and not self._imperatively_negated(i):
                return True
            if any(self._phrase_at(i, phrase) for phrase in lexicon.STOP_PHRASES):
                return True
            if word in lexicon.STILL_VERBS and self._stillness_at(i):
                return True
            if (word in _MOTION_NEGATORS or word == "no" and self._is_negator(i)) and self._negated_motion_at(i):
                return True
        markers = self.repair_markers
        return bool(markers) and not self._has_content(markers[-1][1], len(self.tokens))

    def _imperatively_negated(self, i: int) -> bool:
        """ "never", "without" or "no" right before word i, or "do not" with only fillers before it in the clause."""
        if self.word(i - 1) in {"never", "without", "no"}:
            return True
        if not (self.word(i - 1) == "not" and self.word(i - 2) == "do"):
            return False
        j = i - 3
        while self.word(j) in lexicon.FILLERS:
            j -= 1
        return self.word(j) is None

    def _negated_before(self, i: int) -> bool:
        return any(self.word(j) in _NEGATED_STOP_BEFORE for j in (i - 1, i - 2) if j >= 0 and self._same_clause(j, i))

    def _same_clause(self, a: int, b: int) -> bool:
        return all(self.tokens[k].word is not None for k in range(min(a, b), max(a, b) + 1))

    def _phrase_at(self, i: int, phrase: tuple[str, ...]) -> bool:
        return all(self.word(i + k) == part for k, part in enumerate(phrase))

    def _stillness_at(self, i: int) -> bool:
        if self.word(i - 1) in lexicon.DETERMINERS or self._negated_before(i):
            return False
        j = i + 1
        while self.word(j) in _STILL_SKIPPABLE:
            j += 1
        following = self.word(j)
        if self._clause_rest_is_filler(j):
            return self.word(i) in lexicon.STILL_VERBS_ALONE
        return following in lexicon.STILL_COMPLEMENTS or following == "where" or (following == "in" and self.word(j + 1) == "place")

    def _clause_rest_is_filler(self, j: int) -> bool:
        """Nothing but fillers from token j to the end of its clause."""
        while self.word(j) is not None:
            if self.word(j) not in lexicon.FILLERS:
                return False
            j += 1
        return True

    def _is_negator(self, i: int) -> bool:
        word = self.word(i)
        if word in lexicon.NEGATORS:
            return True
        return word == "no" and self.word(i + 1) in lexicon.NO_NEGATES_BEFORE

    def _negated_motion_at(self, i: int) -> bool:
        j = i + 1
        while self.word(j) in _MOTION_SKIPPABLE:
            j += 1
        if self.word(j) not in lexicon.MOTION_WORDS:
            return False
        rest = []
        k = j + 1
        while self.word(k) is not None:
            rest.append(k)
            k += 1
        return not any(
            self._directions.get(id(self.tokens[m])) or self.word(m) in lexicon.OBJECT_OF_WORD or self.word(m) in lexicon.VERB_CLASS_OF_WORD
            for m in rest
        )

    # -- self-repair -----------------------------------------------------------------------
    @cached_property
    def repair_markers(self) -> list[tuple[int, int, tuple[str, ...]]]:
        """(first token, one past the last token, marker) of every repair marker, in order."""
        found: list[tuple[int, int, tuple[str, ...]]] = []
        i = 0
        while i < len(self.tokens):
            marker = next((m for m in lexicon.REPAIR_MARKERS if self._phrase_at(i, m) and self._marker_applies(i, m)), None)
            if marker is None:
                i += 1
                continue
            found.append((i, i + len(marker), marker))
            i += len(marker)
        return found

    def _marker_applies(self, i: int, marker: tuple[str, ...]) -> bool:
        after = self.word(i + len(marker))
        if marker == ("no",):
            return after not in lexicon.NO_NEGATES_BEFORE
        if marker == ("rather",):
            return after != "than"
        if marker in (("hold", "on"), ("hang", "on")):
            return after != "to"
        return True

    def _has_content(self, start: int, end: int) -> bool:
        return any(t.word is not None and t.word not in lexicon.FILLERS for t in self.tokens[start:end])

    def after_last_repair(self) -> tuple[list[Token], bool]:
        """(the tokens after the last repair marker with words before it, whether anything was cut)."""
        markers = self.repair_markers
        cut_at = 0
        for start, end, marker in markers:
            if marker != ("no",) or self._has_content(0, start):
                cut_at = end
        segment = self.tokens[cut_at:]
        while segment and segment[0].word is None:
            segment = segment[1:]
        return segment, cut_at > 0


def _negation_scope(clause: list[Token]) -> list[bool]:
    """Per word of a clause: is it under a negation (module docstring)."""
    scoped = [False] * len(clause)
    words = [t.word for t in clause]
    i = 0
    while i < len(clause):
        length = _negator_length(words, i)
        if not length:
            i += 1
            continue
        end = len(clause)
        if words[i] == "without":
            end = next((k for k in range(i + 1, len(clause)) if words[k] in _WITHOUT_SCOPE_ENDS), len(clause))
        for k in range(i, end):
            scoped[k] = True
        i = end
    return scoped


def _negator_length(words: list[str | None], i: int) -> int:
    """How many words the negator at i spans (0: none there)."""
    for phrase in lexicon.MULTIWORD_NEGATORS:
        if tuple(words[i : i + len(phrase)]) == phrase:
            return len(phrase)
    if words[i] in lexicon.NEGATORS:
        return 1
    following = words[i + 1] if i + 1 < len(words) else None
    return 1 if words[i] == "no" and following in lexicon.NO_NEGATES_BEFORE else 0


def _bare_no_after_a_direction(clause: list[Token], words: _Words) -> bool:
    """A negating "no" follows a direction in the clause ("left no right": a repair or a negation?)."""
    seen_direction = False
    for i, token in enumerate(clause):
        following = clause[i + 1].word if i + 1 < len(clause) else None
        if token.word == "no" and following in lexicon.NO_NEGATES_BEFORE and seen_direction:
            return True
        seen_direction = seen_direction or words.direction(token) is not None
    return False


def _is_negated_clause(clause: list[Token], scoped: list[bool]) -> bool:
    """Its first word that is not a filler is a negator."""
    for token, negated in zip(clause, scoped):
        if negated:
            return True
        if token.word not in lexicon.FILLERS:
            return False
    return False


def _objects(tokens: list[Token]) -> frozenset[str]:
    named = set()
    for token, following in zip(tokens, [*tokens[1:], None]):
        if following is not None and (token.word, following.word) in lexicon.MODIFIER_NOUNS:
            continue
        if token.word in lexicon.OBJECT_OF_WORD:
            named.add(lexicon.OBJECT_OF_WORD[token.word])
    return frozenset(named)


def _motions(tokens: list[Token]) -> dict[str, str]:
    named: dict[str, str] = {}
    for token in tokens:
        kind = lexicon.VERB_CLASS_OF_WORD.get(token.word or "")
        if kind is not None:
            named.setdefault(kind, token.word)  # type: ignore[arg-type]
    return named


def says_stop(raw: object) -> bool:
    """Whether a raw utterance (screened first, `language.utterance`) asks the arm to stop; for
    controllers without a language model, which must still obey a spoken stop."""
    screened = screen_utterance(raw)
    return screened.text is not None and read_utterance(screened.text).stop
