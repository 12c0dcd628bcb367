"""The lexical reading of utterances (stop, self-repair, negation, one request), the consistency of
words with an intent, and screening of bytes: the rules of `language.reading`,
`language.consistency` and `language.utterance`, on generated phrasings and on every packaged one.

No encoder is needed here: these rules decide before it. `test_language_safety.py` runs the same
cases through a real trained run.
"""

from __future__ import annotations

import itertools
import json

import pytest

from lilac_robot.data.annotations import load_phrasings
from lilac_robot.errors import UserInputError
from lilac_robot.intents import CORRECTION_IDS, INTENT_IDS, STOP_INTENT
from lilac_robot.language.consistency import inconsistency
from lilac_robot.language.lexicon import DIRECTION_WORDS
from lilac_robot.language.reading import read_utterance, says_stop
from lilac_robot.language.tokens import tokenize
from lilac_robot.language.utterance import printable, screen_utterance
from lilac_robot.users.vocabulary import DEFAULT_VOCABULARY_PATH, load_vocabulary

TRANSLATIONS = ("left", "right", "forward", "backward", "up", "down")
# One everyday word per translation, as a person would say it after "go" or "move it".
SAID = {"left": "left", "right": "right", "forward": "forward", "backward": "back", "up": "up", "down": "down"}


def _read(text: str):
    screened = screen_utterance(text)
    assert screened.text is not None, screened.reason
    return read_utterance(screened.text)


def _accepted_as(text: str, intent: str) -> bool:
    """Whether the words of `text` could be acted on as `intent` (no stop, a request left, consistent)."""
    reading = _read(text)
    return not reading.stop and reading.request is not None and inconsistency(reading, intent) is None


def _variants(phrase: str) -> list[str]:
    """Case and punctuation variants of a phrase."""
    return [
        phrase,
        phrase.upper(),
        phrase.capitalize() + "!",
        f"{phrase}.",
        f"{phrase}!!!",
        f"...{phrase}...",
        f"please, {phrase}",
        f"{phrase} now",
        f"  {phrase.title()}  ?",
    ]


STOPS = [
    "stop", "halt", "freeze", "hold still", "don't move", "emergency stop", "stop moving", "stop it", "stop the robot",
    "do not move", "dont move", "don\u2019t move", "never move", "e-stop", "emergency", "abort", "cease", "whoa", "that's enough",
    "enough", "wait", "hold on", "hang on", "hold it", "hold it right there", "stay where you are", "stay put", "keep still",
    "stand still", "be still", "pause", "stop right there", "stop going left", "no more", "slow down", "too fast", "quit moving",
    "stop, go left", "left, no wait, stop", "no", "no no no", "nope", "left, no", "it won't stop", "I can't stop it",
    "\uff33\uff34\uff2f\uff30", "st\u200bop",
]  # fmt: skip


@pytest.mark.parametrize("phrase", STOPS)
def test_stop_words_and_phrases_stop_in_any_case_and_punctuation(phrase: str) -> None:
    for text in _variants(phrase):
        assert _read(text).stop, text
        assert says_stop(text), text


@pytest.mark.parametrize(
    "text",
    ["don't stop", "never stop", "please do not stop", "without stopping, go left", "keep going left", "take it off the stand", "hold the cup over the bowl and tilt it",
     "take hold of the basket handle and lower it onto the tray", "let it go inside", "no, further left", "no, to the left",
     "wait, go left", "hold on, move up"],
)  # fmt: skip
def test_what_merely_contains_a_stop_word_is_no_stop(text: str) -> None:
    assert not _read(text).stop


NEGATIONS = ["not {w}", "not to the {w}", "don't go {w}", "do not go {w}", "never go {w}", "please don't move it {w}",
             "do not move it {w}", "you shouldn't go {w}", "I don't want it to go {w}", "no further {w}", "dont go {w} please",
             "avoid going {w}", "do NOT go {w}", "nope, not {w}", "too far {w}", "a bit less {w}", "that's too far {w}"]  # fmt: skip


@pytest.mark.parametrize("template", NEGATIONS)
def test_a_negated_direction_is_never_accepted_as_that_direction(template: str) -> None:
    for intent in TRANSLATIONS:
        for word in sorted(DIRECTION_WORDS[intent]):
            text = template.format(w=word)
            reading = _read(text)
            assert not _accepted_as(text, intent), (text, reading)
            assert reading.stop or reading.refusal or intent in reading.negated or intent not in reading.asserted
    for text in ("please don't lower it", "don't raise the arm", "never go forward", "don't drop it"):
        assert all(not _accepted_as(text, intent) for intent in CORRECTION_IDS if intent != "twist-left"), text


@pytest.mark.parametrize("text", ["no, to the left", "no no, more left", "no, further left", "no to the left", "no, go left", "No! Left."])
def test_no_as_a_discourse_marker_keeps_the_correction(text: str) -> None:
    reading = _read(text)
    assert reading.asserted == {"left": "left"} and not reading.negated
    assert _accepted_as(text, "left") and not _accepted_as(text, "right")


def test_a_negated_clause_leaves_the_asserted_one() -> None:
    assert _read("not left, right").request == "right" and _accepted_as("not left, right", "right")
    assert _read("don't go up, go down").request == "go down" and _accepted_as("don't go up, go down", "down")
    assert _accepted_as("go left, not right", "left") and not _accepted_as("go left, not right", "right")
    assert _accepted_as("go left rather than right", "left") and not _accepted_as("go left rather than right", "right")
    assert _read("left no right").refusal  # a repair without its comma, or a negation? neither is acted on
    assert not _accepted_as("don't put the banana in the basket", "pick-banana")


REPAIRS = ["{a}, no wait, {b}", "to the {a}, I mean {b}", "{a} -- sorry, {b}", "{a}, actually {b}", "{a}, or rather {b}",
           "go {a} no wait go {b}", "{a} sorry {b}", "move {a}, scratch that, move {b}", "{a}... I meant {b}", "{a}, no, {b}"]  # fmt: skip


@pytest.mark.parametrize("template", REPAIRS)
def test_a_self_repair_takes_its_last_clause(template: str) -> None:
    for first, last in itertools.permutations(TRANSLATIONS, 2):
        text = template.format(a=SAID[first], b=SAID[last])
        reading = _read(text)
        assert set(reading.asserted) == {last}, (text, reading)
        assert _accepted_as(text, last) and not _accepted_as(text, first), text


def test_contradictory_directions_are_no_correction() -> None:
    for text in ("left right up down", "up down up down", "left and right", "go up and down", "forward backward"):
        assert not any(_accepted_as(text, intent) for intent in INTENT_IDS), text
    for first, second in itertools.permutations(TRANSLATIONS, 2):  # two directions at once: neither correction
        text = f"go {SAID[first]} and {SAID[second]}"
        assert not _accepted_as(text, first) and not _accepted_as(text, second), text


@pytest.mark.parametrize(
    ("text", "intent", "word"),
    [
        ("no, more to the right", "left", "right"),
        ("roll the wrist clockwise", "twist-left", "clockwise"),
        ("turn it counter-clockwise", "twist-right", "counterclockwise"),
        ("raise the bowl", "lower-bowl", "raise"),
        ("go back", "forward", "back"),
        ("right, now go left", "left", "right"),  # both named: not one direction
        ("bump it right", "up", "right"),
        ("no, more to the right", "pick-banana", "right"),  # a task names no lateral direction
        ("pour it to the left", "left", "pour"),
        ("put the banana on the tray", "pick-banana", "tray"),
        ("move the banana left", "left", "banana"),  # a pure correction names no object
        ("go further from me", "backward", "me"),  # "from me" is forward
        ("twist left", "left", "twist"),
        ("left a bit", "twist-left", "turning"),
    ],
)
def test_words_that_do_not_fit_the_matched_intent_refuse_it_and_say_why(text: str, intent: str, word: str) -> None:
    reason = inconsistency(_read(text), intent)
    assert reason is not None and word in reason, reason


@pytest.mark.parametrize(
    ("text", "intent"),
    [("rotate counterclockwise", "twist-left"), ("right, no, left", "left"), ("all right, go left", "left"), ("move away from me", "forward"),
     ("closer to me", "backward"), ("pick up the green bowl and lower it onto the tray", "pick-cereal"), ("lower the bowl", "lower-bowl")],
)  # fmt: skip
def test_words_that_fit_pass(text: str, intent: str) -> None:
    assert _accepted_as(text, intent)


def test_a_bag_of_words_is_not_one_request() -> None:
    assert "more than once" in _read("put tray put up banana").refusal
    assert "joined" in _read("tip pour cup").refusal
    assert _read("grab the cup and pour").request is not None


def _packaged_phrasings() -> list[tuple[str, str, str]]:
    vocabulary = load_vocabulary()
    sources = {"annotations": load_phrasings(), "vocabulary": vocabulary.phrasings, "ambiguous": vocabulary.ambiguous}
    return [(source, intent, text) for source, table in sources.items() for intent, texts in table.items() for text in texts]


def test_every_packaged_phrasing_reads_unchanged_and_fits_its_intent() -> None:
    """The rules refuse none of the training or evaluation phrasings: each is encoded as it is and
    its words fit its own intent, so what the encoder accepted before is accepted now."""
    phrasings = _packaged_phrasings()
    assert len(phrasings) > 300
    for source, intent, text in phrasings:
        screened = screen_utterance(text).text
        reading = read_utterance(screened)
        assert not reading.stop, (source, text)
        assert reading.request == screened, (source, text, reading.refusal)
        assert inconsistency(reading, intent) is None, (source, text, inconsistency(reading, intent))


def test_a_vocabulary_may_not_hold_stop_or_phrasings_that_ask_for_nothing(tmp_path) -> None:
    raw = json.loads(DEFAULT_VOCABULARY_PATH.read_text(encoding="utf-8"))
    for key, phrasing, message in (
        (STOP_INTENT, "stop", "'stop' is not an intent"),
        ("left", "stop going left", "reads as a stop"),
        ("left", "don't go left", "where not to go"),
    ):
        broken = {**raw, key: [phrasing]}
        path = tmp_path / "vocabulary.json"
        path.write_text(json.dumps(broken), encoding="utf-8")
        with pytest.raises(UserInputError, match=message):
            load_vocabulary(path)


def test_tokens_join_hyphens_split_contractions_and_cut_clauses() -> None:
    words = [t.word for t in tokenize("Don\u2019t go counter-clockwise -- the cup's e stop, ok?")]
    assert words == ["do", "not", "go", "counterclockwise", None, "the", "cup", "estop", None, "ok", None]


BIDI = [
    "\u202a",
    "\u202b",
    "\u202c",
    "\u202d",
    "\u202e",
    "\u2066",
    "\u2067",
    "\u2068",
    "\u2069",
    "\u200e",
    "\u200f",
    "\u061c",
    "\u200b",
    "\ufeff",
]


def test_bidirectional_controls_and_undecodable_bytes_are_removed() -> None:
    for control in BIDI:
        assert screen_utterance(f"go{control} le{control}ft").text == "go left"
        assert control not in printable(f"stop{control}")
    argv_bytes = b"go le\xff\xfeft".decode("utf-8", errors="surrogateescape")  # how Python hands over argv
    assert screen_utterance(argv_bytes).text == "go left"
    printable(argv_bytes).encode("utf-8")  # strict: no lone surrogate is left
    assert screen_utterance("st\ufffdop").text == "stop"
    junk = bytes(range(128, 256)).decode("utf-8", errors="surrogateescape")
    assert "binary" in screen_utterance(junk).reason
    assert "empty" in screen_utterance("\u202e" * 10).reason
