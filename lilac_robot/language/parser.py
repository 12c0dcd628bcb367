# Exercised by tests/test_language_safety.py, tests/test_control_imitation.py
"""`UtteranceParser`: utterance -> `ParseResult`, the whole language chain of docs/architecture.md.

screen (`utterance`) -> read (`reading`: stop, self-repair, negation) -> encode (`encoder`) ->
match (`exemplars`: intent classifier, nearest exemplar, similarity threshold) -> check the words
against the intent (`consistency`) -> gate alpha (`gates`). It never raises on odd strings: what
cannot be understood comes back rejected with a reason. Similarities are cosine, in [-1, 1].
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from lilac_robot.intents import STOP_INTENT
from lilac_robot.language.consistency import inconsistency
from lilac_robot.language.encoder import SentenceEncoder
from lilac_robot.language.exemplars import ExemplarIndex, Match, Neighbour
from lilac_robot.language.gates import AlphaGate
from lilac_robot.language.prompt_gate import PromptGate
from lilac_robot.language.reading import Reading, read_utterance
from lilac_robot.language.teaching import TeachingRefused, teaching_refusal
from lilac_robot.language.utterance import printable, screen_utterance

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParseResult:
    """What an utterance was understood as.

    intent is `intents.STOP_INTENT` for a stop (decided from the words alone,
    `language.reading`; accepted, with no exemplar, similarity or alpha), else the intent
    classifier's choice, and exemplar/similarity the nearest training exemplar of that intent
    (`ExemplarIndex.match`; None/0 when nothing could be encoded); `accepted` says whether it is
    close enough to act on and its words fit the intent (`language.consistency`); alpha is the
    gate's value for an accepted utterance (None when rejected or a stop); `closest` the top three
    `Neighbour(exemplar, intent, similarity)` of any intent; `reason` says why a rejected
    utterance was refused; `intent_confidence` is the classifier's p(intent | utterance) (None
    when there is no classifier). `utterance` is the text as given, made printable
    (`language.utterance.printable`). `taught` is the taught phrase it matched
    (`language.teaching`); `exemplar` is then the training exemplar that phrase stands for, and
    the gate's alpha is that exemplar's.
    """

    utterance: str
    exemplar: str | None
    intent: str | None
    similarity: float | None
    accepted: bool
    alpha: float | None
    gate: str
    closest: tuple[Neighbour, ...]
    reason: str | None = None
    intent_confidence: float | None = None
    taught: str | None = None

    @property
    def accepted_alpha(self) -> float:
        """alpha of an accepted utterance that is no stop (ValueError for any other)."""
        if self.alpha is None:
            raise ValueError(f"{self.utterance!r} has no alpha (rejected, or a stop)")
        return self.alpha

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (closest as [{exemplar, intent, similarity}])."""
        value = asdict(self)
        value["closest"] = [n._asdict() for n in self.closest]
        return value


class UtteranceParser:
    """Utterance -> ParseResult: screening, the lexical reading (stop, self-repair, negation), the
    encoder, the exemplar index, the consistency check and the gate."""

    def __init__(
        self, index: ExemplarIndex, gate: AlphaGate, encoder: SentenceEncoder, *, intent_rule: str = "classifier", lexical: bool = True
    ) -> None:
        """`intent_rule` and `lexical` exist to measure alternatives (`lilac retrieval`); the
        defaults are what runs use: the intent classifier, with the lexical reading and the
        consistency check on (`lexical=False`: the whole cleaned text is encoded, no stop, no check)."""
        self.index = index
        self.gate = gate
        self.encoder = encoder
        self.intent_rule = intent_rule
        self.lexical = lexical

    def _read(self, utterance: object) -> tuple[str, Reading | None, np.ndarray | None, str | None]:
        """(printable text, reading, unit embedding of its request, reason); the embedding is None
        for a stop and for anything refused before the encoder (then `reason` says why)."""
        text = printable(utterance)
        screened = screen_utterance(utterance)
        if screened.text is None:
            return text, None, None, screened.reason
        reading = read_utterance(screened.text) if self.lexical else Reading(screened.text, request=screened.text)
        if reading.request is None:
            return text, reading, None, reading.refusal
        try:
            return text, reading, self.encoder.encode([reading.request])[0], None
        except Exception as error:  # noqa: BLE001 -- a tokenizer failure on odd input must not stop the robot
            log.warning("could not encode %r: %s", reading.request[:80], error)
            return text, None, None, f"the utterance could not be encoded ({type(error).__name__})"

    def _gate_name(self) -> str:
        if isinstance(self.gate, PromptGate) and self.gate.last_fallback_reason is not None:
            return f"prompt->{self.gate.fallback.name}"
        return self.gate.name

    def parse(self, utterance: object) -> ParseResult:
        """Never raises: anything that cannot be understood comes back rejected with a reason."""
        text, reading, embedding, reason = self._read(utterance)
        if reading is not None and reading.stop:
            return ParseResult(text, None, STOP_INTENT, None, True, None, self.gate.name, ())
        if embedding is None or reading is None or reading.request is None:
            return ParseResult(text, None, None, 0.0, False, None, self.gate.name, (), reason)
        closest = tuple(self.index.nearest(embedding, 3))
        match = self.index.match(embedding, self.intent_rule)
        reason = self._refusal(reading, match)
        if reason is not None:
            return ParseResult(
                text,
                match.exemplar,
                match.intent,
                match.similarity,
                False,
                None,
                self.gate.name,
                closest,
                reason,
                match.confidence,
                match.taught,
            )
        alpha = self._alpha(reading.request, embedding, match)
        return ParseResult(
            text,
            match.exemplar,
            match.intent,
            match.similarity,
            True,
            alpha,
            self._gate_name(),
            closest,
            None,
            match.confidence,
            match.taught,
        )

    def _alpha(self, request: str, embedding: np.ndarray, match: Match) -> float:
        """The gate's alpha for the request; a taught phrase gets that of the exemplar it stands for."""
        if match.taught is not None:
            return float(self.gate.alpha(match.exemplar, self.index.embeddings[self.index.row_of(match.exemplar)], match.exemplar))
        return float(self.gate.alpha(request, embedding, match.exemplar))

    def teaching(self, utterance: object, intent: str) -> tuple[str, np.ndarray]:
        """(phrase, unit embedding) to teach `utterance` as `intent`: its request as the reading
        leaves it; `TeachingRefused` with the reason when it cannot be taught (`language.teaching`)."""
        _, reading, embedding, reason = self._read(utterance)
        refusal = teaching_refusal(reading, reason, intent, self.index)
        if refusal is not None:
            raise TeachingRefused(refusal)
        assert reading is not None and reading.request is not None and embedding is not None
        return reading.request, embedding

    def _refusal(self, reading: Reading, match: Match) -> str | None:
        """Why `match` must not be acted on (too dissimilar, or the words do not fit its intent), else None."""
        if not self.index.accepts(match.similarity):
            return f"not understood: the closest known utterance is {match.exemplar!r} (similarity {match.similarity:.2f} < {self.index.threshold:.2f})"
        return inconsistency(reading, match.intent) if self.lexical else None

    def gate_value(self, utterance: object) -> dict[str, Any]:
        """{"utterance", "alpha", "gate", "accepted", "reason"}: the gate's alpha for any encodable
        utterance, accepted by the index or not (for inspecting gates); alpha None if refused or a
        stop (which has no alpha), with "intent": "stop"."""
        text, reading, embedding, reason = self._read(utterance)
        if reading is not None and reading.stop:
            return {"utterance": text, "alpha": None, "gate": self.gate.name, "accepted": True, "reason": None, "intent": STOP_INTENT}
        if embedding is None or reading is None or reading.request is None:
            return {"utterance": text, "alpha": None, "gate": self.gate.name, "accepted": False, "reason": reason}
        match = self.index.match(embedding, self.intent_rule)
        alpha = self._alpha(reading.request, embedding, match)
        return {
            "utterance": text,
            "alpha": alpha,
            "gate": self._gate_name(),
            "accepted": self._refusal(reading, match) is None,
            "reason": None,
        }
