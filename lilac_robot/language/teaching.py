"""Teaching a run's exemplar index a phrase, and the index versions the run keeps on disk.

When an utterance is rejected or misunderstood, the person may say which intent c they meant.
The phrase p taught is the utterance's request (the words `language.reading` leaves after
self-repair and negation, what the encoder embeds). It joins the index as one more row
(`exemplars` module docstring):

    row p:      embedding emb(p), intent c, standing for e_c(p) = argmax_{e: intent(e) = c, e trained} <emb(p), emb(e)>

and the intent classifier is refitted on all N + 1 rows, warm-started from the current one
(single-threaded BLAS: on two busy cores a threaded fit of this size is ten times slower). Saying
p again then matches row p at similarity 1, which clears any threshold.

What cannot be taught (`teaching_refusal`), so that teaching never overrides the lexical reading:
anything the reading refuses or reads as a stop (it runs before the index, so a stop or a negation
inside a taught phrase still acts as one), an intent the run has no training exemplar of, an
intent the words contradict (`language.consistency`: a taught "go right" can never mean left), and
a training exemplar itself. Re-teaching a taught phrase moves it to the new intent.

Versions (`IndexVersions`), inside the run directory (its training files never change):

    RUN/taught/current.json        {"version": v}     (absent: version 0, the index as trained)
    RUN/taught/v0001.safetensors   the taught phrases' embeddings (M, dim) and the classifier
                                   refitted on all N + M rows (W, b); its metadata holds the
                                   phrases (all of them, in row order), the classifier's intents,
                                   the parent version and the SHA-256 of the exemplars.json they extend

A version is one file written atomically (temporary file, fsync, rename), then the pointer is
replaced the same way, so a crash leaves the previous version in force and no torn one. Undo
moves the pointer to the parent version; no version is ever deleted, so every version a session
log names can be loaded again (`lilac replay`).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.intents import STOP_INTENT
from lilac_robot.io import write_bytes_atomic, write_json_atomic
from lilac_robot.language.consistency import inconsistency
from lilac_robot.language.exemplars import INDEX_FILE, ExemplarIndex
from lilac_robot.language.intent_classifier import IntentClassifier
from lilac_robot.language.reading import Reading

TAUGHT_DIR: Final[str] = "taught"
CURRENT_FILE: Final[str] = "current.json"
TAUGHT_FORMAT: Final[str] = "lilac-robot taught phrases"
_VERSION_FILE = re.compile(r"^v(\d{4,})\.safetensors$")


class TeachingRefused(UserInputError):
    """The phrase cannot be taught for that intent; the message says why in one sentence."""


@dataclass(frozen=True)
class TaughtPhrase:
    """One taught row: the phrase, the intent it was taught for, the training exemplar it stands for."""

    phrase: str
    intent: str
    stands_for: str


def taught_phrases(index: ExemplarIndex) -> list[TaughtPhrase]:
    """The taught rows of `index`, in row order."""
    return [
        TaughtPhrase(u, i, index.stands_for[u])
        for u, i in zip(index.utterances[index.training_size :], index.intents[index.training_size :])
    ]


def teaching_refusal(reading: Reading | None, reason: str | None, intent: str, index: ExemplarIndex) -> str | None:
    """Why the utterance read as `reading` cannot be taught as `intent` (one sentence), or None.

    `reason` is why screening refused the utterance when `reading` is None.
    """
    if reading is None:
        return f"cannot teach it: {reason or 'the utterance could not be read'}"
    if reading.stop:
        return "cannot teach it: it reads as a stop, which always halts the arm whatever is taught"
    if reading.request is None:
        return f"cannot teach it: {(reading.refusal or 'it asks for nothing').removeprefix('not understood: ')}"
    if intent == STOP_INTENT:
        return "cannot teach a stop: stop words halt the arm without being taught"
    if intent not in index.intents[: index.training_size]:
        return f"cannot teach it as {intent!r}: this run has no training utterance of that intent to stand for"
    contradiction = inconsistency(reading, intent)
    if contradiction is not None:
        return f"cannot teach it as {intent!r}: {contradiction.removeprefix('not understood: ')}"
    if reading.request in index.utterances[: index.training_size]:
        trained = index.intents[index.row_of(reading.request)]
        return f"cannot teach it: {reading.request!r} is already a training utterance of {trained!r}"
    return None


def with_taught_phrase(index: ExemplarIndex, phrase: str, embedding: np.ndarray, intent: str) -> ExemplarIndex:
    """`index` with `phrase` (unit `embedding` (dim,)) taught as `intent` (see the module docstring).

    A phrase taught before is moved to `intent`. The caller has checked `teaching_refusal`.
    """
    keep = [i for i in range(index.size) if index.utterances[i] != phrase]
    training = np.arange(index.training_size)
    of_intent = training[np.asarray(index.intents[: index.training_size]) == intent]
    similarities = index.embeddings[of_intent] @ np.asarray(embedding, dtype=np.float32)
    stands_for = {u: e for u, e in index.stands_for.items() if u != phrase}
    stands_for[phrase] = index.utterances[int(of_intent[int(np.argmax(similarities))])]
    utterances = tuple(index.utterances[i] for i in keep) + (phrase,)
    intents = tuple(index.intents[i] for i in keep) + (intent,)
    embeddings = np.concatenate([index.embeddings[keep], np.asarray(embedding, dtype=np.float32)[None]])
    classifier = refit_classifier(embeddings, intents, index.classifier)
    return ExemplarIndex(utterances, intents, embeddings, index.threshold, index.selection, classifier, stands_for)


def refit_classifier(embeddings: np.ndarray, intents: tuple[str, ...], previous: IntentClassifier | None) -> IntentClassifier:
    """The intent classifier fitted on every row, warm-started from `previous`, single-threaded."""
    from threadpoolctl import threadpool_limits

    start = previous if previous is not None and previous.intents == tuple(sorted(set(intents))) else None
    with threadpool_limits(limits=1, user_api="blas"):
        return IntentClassifier.fit(embeddings, intents, start=start)


def base_fingerprint(run_dir: Path) -> str:
    """SHA-256 of the run's exemplars.json: which trained index a version extends."""
    try:
        return hashlib.sha256((Path(run_dir) / INDEX_FILE).read_bytes()).hexdigest()
    except OSError as error:
        raise UserInputError(f"cannot read {Path(run_dir) / INDEX_FILE} ({error.strerror}); retrain the run") from None


class IndexVersions:
    """The index versions of one run directory (see the module docstring). Not safe for two
    processes teaching the same run at once; one process serialises its own calls."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self.folder = self.run_dir / TAUGHT_DIR

    @property
    def current(self) -> int:
        """The version in force: 0 (the trained index) unless the pointer names another."""
        path = self.folder / CURRENT_FILE
        if not path.is_file():
            return 0
        try:
            version = json.loads(path.read_text(encoding="utf-8"))["version"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise UserInputError(f"{path} is damaged ({error}); delete it to go back to the trained exemplars") from None
        if not isinstance(version, int) or isinstance(version, bool) or version < 0:
            raise UserInputError(f"{path} names version {version!r}, not a version number; delete it to go back to the trained exemplars")
        return version

    def versions(self) -> list[int]:
        """Every saved version number, ascending (0 not included)."""
        if not self.folder.is_dir():
            return []
        return sorted(int(m.group(1)) for p in self.folder.iterdir() if p.is_file() and (m := _VERSION_FILE.match(p.name)))

    def _path_of(self, version: int) -> Path:
        return self.folder / f"v{version:04d}.safetensors"

    def _read(self, version: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(metadata, tensors) of a saved version; one sentence when it is missing or damaged."""
        from safetensors import SafetensorError, safe_open

        path = self._path_of(version)
        try:
            with safe_open(str(path), framework="numpy") as handle:
                raw = handle.metadata() or {}
                tensors = {name: handle.get_tensor(name) for name in handle.keys()}
            meta = {key: json.loads(value) for key, value in raw.items()}
        except (OSError, ValueError, SafetensorError) as error:
            raise UserInputError(
                f"index version {version} of {self.run_dir} is missing or damaged ({error}); choose another or delete {self.folder / CURRENT_FILE} to go back to the trained exemplars"
            ) from None
        if meta.get("format") != TAUGHT_FORMAT:
            raise UserInputError(
                f"{path} is not a taught-phrases file; delete {self.folder / CURRENT_FILE} to go back to the trained exemplars"
            )
        return meta, tensors

    def parent_of(self, version: int) -> int:
        """The version `version` was taught on top of (0 for the first)."""
        return 0 if version == 0 else int(self._read(version)[0]["parent"])

    def load(self, base: ExemplarIndex, version: int | None = None) -> ExemplarIndex:
        """`base` (the run's trained index) with the taught phrases of `version` (default: current)."""
        version = self.current if version is None else version
        if version == 0:
            return base
        meta, tensors = self._read(version)
        if meta.get("base") != base_fingerprint(self.run_dir):
            raise UserInputError(
                f"index version {version} of {self.run_dir} was taught to other exemplars than the run has now (it was retrained); delete {self.folder} to start teaching afresh"
            )
        try:
            phrases = [TaughtPhrase(p["phrase"], p["intent"], p["stands_for"]) for p in meta["phrases"]]
            classifier = IntentClassifier(tuple(meta["intents"]), tensors["classifier_weights"], tensors["classifier_bias"])
            return ExemplarIndex(
                base.utterances + tuple(p.phrase for p in phrases),
                base.intents + tuple(p.intent for p in phrases),
                np.concatenate([base.embeddings, tensors["embeddings"].astype(np.float32)]),
                base.threshold,
                base.selection,
                classifier,
                {p.phrase: p.stands_for for p in phrases},
            )
        except (ValueError, KeyError, TypeError) as error:
            raise UserInputError(
                f"index version {version} of {self.run_dir} is damaged ({error}); delete {self.folder / CURRENT_FILE} to go back to the trained exemplars"
            ) from None

    def save(self, index: ExemplarIndex, parent: int) -> int:
        """Write `index`'s taught phrases as a new version on top of `parent` and make it current."""
        from safetensors.numpy import save

        assert index.classifier is not None
        version = max(self.versions(), default=0) + 1
        meta = {
            "format": TAUGHT_FORMAT, "version": version, "parent": parent, "base": base_fingerprint(self.run_dir),
            "intents": list(index.classifier.intents),
            "phrases": [{"phrase": p.phrase, "intent": p.intent, "stands_for": p.stands_for} for p in taught_phrases(index)],
        }  # fmt: skip
        tensors = {
            "embeddings": np.ascontiguousarray(index.embeddings[index.training_size :], dtype=np.float32),
            "classifier_weights": index.classifier.weights,
            "classifier_bias": index.classifier.bias,
        }
        self.folder.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(self._path_of(version), save(tensors, metadata={key: json.dumps(value) for key, value in meta.items()}))
        self.select(version)
        return version

    def select(self, version: int) -> None:
        """Make `version` (0: the trained index) the one runs load from now on."""
        if version != 0 and version not in self.versions():
            raise UserInputError(f"{self.run_dir} has no index version {version}; choose one of 0, {', '.join(map(str, self.versions()))}")
        self.folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.folder / CURRENT_FILE, {"version": version})
