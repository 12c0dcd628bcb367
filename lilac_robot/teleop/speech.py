"""Speech input: push-to-talk utterances cut from the microphone by level, then transcribed.

The "new correction" button arms the listener (`SpeechConsole.open_prompt`); audio blocks reach
`SpeechConsole.feed` from the microphone's thread; `UtteranceSegmenter` cuts one utterance out of
them; a worker thread hands it to a `Transcriber` (a local faster-whisper model, `load_whisper`),
and the text becomes the step's utterance through the same path as a typed line. While the
listener is armed or transcribing, `prompting` is True, so `HumanInput` holds the robot still.

Segmenting (`SegmenterSettings`). Audio is cut into frames of F seconds with level
L = 20 log10(rms) dBFS (rms of samples in [-1, 1]). The noise floor N is the lowest level seen
since arming; a frame is speech when L >= max(min_level_dbfs, N + above_noise_db). The utterance
starts at the first of `onset_s` worth of consecutive speech frames (`pre_roll_s` of audio before
it is kept so soft first sounds are not cut), and ends after `end_silence_s` of consecutive
non-speech frames (short pauses between words do not end it; `pre_roll_s` of that silence is
kept) or at `max_utterance_s`. Nothing
said within `listen_timeout_s` of arming gives an empty result.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import queue
import sys
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np

from lilac_robot.errors import UserInputError

logger = logging.getLogger(__name__)

WHISPER_RATE_HZ = 16_000
"""Whisper models take 16 kHz mono audio."""


class Transcriber(Protocol):
    """Audio -> text: the one step a speech-to-text backend provides."""

    def transcribe(self, samples: np.ndarray, rate_hz: int) -> str:
        """The words in `samples` (mono, float in [-1, 1], `rate_hz` samples per second)."""
        ...


@dataclass(frozen=True)
class SegmenterSettings:
    """Times in s, levels in dBFS; see the module docstring."""

    frame_s: float = 0.02
    onset_s: float = 0.06
    pre_roll_s: float = 0.2
    end_silence_s: float = 0.7
    max_utterance_s: float = 10.0
    listen_timeout_s: float = 6.0
    min_level_dbfs: float = -45.0
    above_noise_db: float = 12.0


@dataclass(frozen=True)
class Heard:
    """What one armed listen produced: the utterance's samples (empty: nothing was said in time)."""

    samples: np.ndarray
    rate_hz: int

    @property
    def duration_s(self) -> float:
        return len(self.samples) / self.rate_hz


def level_dbfs(frame: np.ndarray) -> float:
    """20 log10(rms) of samples in [-1, 1]; -inf for digital silence."""
    rms = math.sqrt(float(np.mean(np.square(frame, dtype=np.float64))))
    return 20.0 * math.log10(rms) if rms > 0 else -math.inf


class UtteranceSegmenter:
    """Cuts one utterance out of audio fed in blocks of any length (see the module docstring)."""

    def __init__(self, rate_hz: int, settings: SegmenterSettings | None = None) -> None:
        self.rate_hz = rate_hz
        self.settings = s = settings or SegmenterSettings()
        self._frame = max(1, round(s.frame_s * rate_hz))
        frame_s = self._frame / rate_hz
        self._onset_frames = max(1, math.ceil(s.onset_s / frame_s - 1e-9))
        self._end_frames = max(1, math.ceil(s.end_silence_s / frame_s - 1e-9))
        self._max_frames = math.ceil(s.max_utterance_s / frame_s)
        self._timeout_frames = math.ceil(s.listen_timeout_s / frame_s)
        self._pre_roll_frames = math.ceil(s.pre_roll_s / frame_s - 1e-9)
        self._before: deque[np.ndarray] = deque(maxlen=self._pre_roll_frames + self._onset_frames)
        self._pending = np.zeros(0, dtype=np.float32)
        self._utterance: list[np.ndarray] = []
        self._noise_floor_dbfs = math.inf
        self._frames_seen = 0
        self._run = 0  # consecutive speech frames before the onset, non-speech frames after it
        self._started = False

    def feed(self, samples: np.ndarray) -> Heard | None:
        """Take more audio; the `Heard` result once the utterance has ended (then stop feeding)."""
        self._pending = np.concatenate([self._pending, np.asarray(samples, dtype=np.float32).reshape(-1)])
        n_frames = len(self._pending) // self._frame
        for i in range(n_frames):
            heard = self._frame_in(self._pending[i * self._frame : (i + 1) * self._frame])
            if heard is not None:
                return heard
        self._pending = self._pending[n_frames * self._frame :]
        return None

    def _frame_in(self, frame: np.ndarray) -> Heard | None:
        s = self.settings
        level = level_dbfs(frame)
        self._noise_floor_dbfs = min(self._noise_floor_dbfs, level)
        speech = level >= max(s.min_level_dbfs, self._noise_floor_dbfs + s.above_noise_db)
        self._frames_seen += 1
        if not self._started:
            self._before.append(frame)
            self._run = self._run + 1 if speech else 0
            if self._run >= self._onset_frames:
                self._started, self._run = True, 0
                self._utterance = list(self._before)
            elif self._frames_seen >= self._timeout_frames:
                return Heard(np.zeros(0, dtype=np.float32), self.rate_hz)
            return None
        self._utterance.append(frame)
        self._run = 0 if speech else self._run + 1
        if self._run >= self._end_frames or len(self._utterance) >= self._max_frames:
            kept = len(self._utterance) - max(0, self._run - self._pre_roll_frames)  # trailing silence: keep pre_roll_s
            return Heard(np.concatenate(self._utterance[:kept]), self.rate_hz)
        return None


class SpeechConsole:
    """A `Console` (see `teleop.human`) that listens when the prompt opens and yields transcripts.

    `feed(block)` is called from the audio thread with mono float samples at `rate_hz`; audio is
    ignored unless the listener is armed. Transcription runs on a worker thread, so neither the
    audio thread nor the control loop waits for it.
    """

    def __init__(self, transcriber: Transcriber, rate_hz: int = WHISPER_RATE_HZ, settings: SegmenterSettings | None = None,
                 out: TextIO | None = None) -> None:  # fmt: skip
        self._transcriber = transcriber
        self.rate_hz = rate_hz
        self._settings = settings
        self._out = out if out is not None else sys.stderr
        self._lock = threading.Lock()
        self._segmenter: UtteranceSegmenter | None = None
        self._prompting = threading.Event()
        self._heard: queue.SimpleQueue[Heard | None] = queue.SimpleQueue()
        self._texts: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._transcribe_heard, name="lilac-speech", daemon=True)
        self._worker.start()

    @property
    def prompting(self) -> bool:
        return self._prompting.is_set()

    def open_prompt(self) -> None:
        """Start listening for one utterance (no effect while already listening or transcribing)."""
        with self._lock:
            if self._prompting.is_set():
                return
            self._prompting.set()
            self._segmenter = UtteranceSegmenter(self.rate_hz, self._settings)
        self._say("listening: speak now")

    def feed(self, samples: np.ndarray) -> None:
        """Audio from the microphone (any block length)."""
        with self._lock:
            if self._segmenter is None:
                return
            heard = self._segmenter.feed(samples)
            if heard is not None:
                self._segmenter = None
                self._heard.put(heard)

    def take_utterance(self) -> str | None:
        try:
            text = self._texts.get_nowait()
        except queue.Empty:
            return None
        self._prompting.clear()
        return text or None

    def close(self) -> None:
        """Stop listening and let the worker finish (it is a daemon: a transcription in flight never blocks exit)."""
        with self._lock:
            self._segmenter = None
        self._heard.put(None)

    def _transcribe_heard(self) -> None:
        while (heard := self._heard.get()) is not None:
            text = ""
            if heard.duration_s == 0:
                self._say("heard nothing; press the correction button and speak again")
            else:
                try:
                    text = " ".join(self._transcriber.transcribe(heard.samples, heard.rate_hz).split())
                except Exception:  # a failing model must not end the session; the person can type or retry
                    logger.exception("speech transcription failed")
                    self._say("could not transcribe that; try again or type it")
                else:
                    self._say(f"heard: {text!r}" if text else "heard no words; try again")
            self._texts.put(text)

    def _say(self, message: str) -> None:
        self._out.write(f"lilac speech: {message}\n")
        self._out.flush()


class WhisperTranscriber:
    """`Transcriber` on a loaded faster-whisper `WhisperModel` (see `load_whisper`)."""

    def __init__(self, model: Any, language: str | None = "en") -> None:
        self.model = model
        self.language = language

    def transcribe(self, samples: np.ndarray, rate_hz: int) -> str:
        """Resample to 16 kHz (linear interpolation) and join the model's segment texts."""
        audio = resample(np.asarray(samples, dtype=np.float32).reshape(-1), rate_hz, WHISPER_RATE_HZ)
        segments, _info = self.model.transcribe(audio, language=self.language, beam_size=1, vad_filter=False)
        return "".join(segment.text for segment in segments).strip()


def resample(samples: np.ndarray, rate_hz: int, target_rate_hz: int) -> np.ndarray:
    """`samples` at `rate_hz` linearly interpolated to `target_rate_hz`, float32."""
    if rate_hz == target_rate_hz or len(samples) == 0:
        return samples.astype(np.float32, copy=False)
    duration_s = len(samples) / rate_hz
    n_out = round(duration_s * target_rate_hz)
    times_s = np.arange(n_out) / target_rate_hz
    return np.interp(times_s, np.arange(len(samples)) / rate_hz, samples).astype(np.float32)


SPEECH_EXTRA_HINT = "install the speech extra with pip install 'lilac-robot[speech]'"


def check_speech_model_folder(path: Path) -> Path:
    """The folder of a faster-whisper (CTranslate2) model with its packages installed, or `UserInputError`."""
    path = Path(path)
    if not path.is_dir():
        raise UserInputError(
            f"--speech-model {path} is not a folder; point it at a local faster-whisper model folder (one holding model.bin)"
        )
    if not (path / "model.bin").is_file():
        raise UserInputError(
            f"--speech-model {path} holds no model.bin; point it at a faster-whisper (CTranslate2) model folder such as a downloaded faster-whisper-small"
        )
    for package, name in (("faster_whisper", "faster-whisper"), ("sounddevice", "sounddevice")):
        if importlib.util.find_spec(package) is None:
            raise UserInputError(f"speech input needs the {name} package, which is not installed; {SPEECH_EXTRA_HINT}")
    return path


def load_whisper(path: Path) -> WhisperTranscriber:
    """The faster-whisper model in `path` on the CPU, or `UserInputError` (missing package, bad model)."""
    path = check_speech_model_folder(path)
    from faster_whisper import WhisperModel

    try:
        model = WhisperModel(str(path), device="cpu", compute_type="int8", local_files_only=True)
    except Exception as error:  # ctranslate2 raises RuntimeError/ValueError/OSError for unreadable models
        raise UserInputError(
            f"could not load the faster-whisper model in {path} ({type(error).__name__}: {error}); check the folder is a complete model"
        ) from None
    return WhisperTranscriber(model)


class Microphone:
    """The default input device through sounddevice (PortAudio): mono float blocks to `on_block`."""

    def __init__(self, on_block: Any, rate_hz: int = WHISPER_RATE_HZ, block_s: float = 0.02) -> None:
        try:
            import sounddevice
        except ImportError:
            raise UserInputError(f"speech input needs the sounddevice package, which is not installed; {SPEECH_EXTRA_HINT}") from None
        except OSError:
            raise UserInputError(
                "speech input needs the PortAudio library, which is missing; install it (e.g. apt-get install libportaudio2)"
            ) from None
        try:
            sounddevice.query_devices(kind="input")
            self._stream = sounddevice.InputStream(
                samplerate=rate_hz, channels=1, dtype="float32", blocksize=round(block_s * rate_hz),
                callback=lambda block, _frames, _time, _status: on_block(block[:, 0].copy()),
            )  # fmt: skip
            self._stream.start()
        except Exception as error:  # PortAudioError, ValueError: no device, unsupported rate
            raise UserInputError(f"no usable microphone for speech input ({error}); plug one in or drop --speech-model") from None

    def close(self) -> None:
        """Stop recording; safe to call twice."""
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
            self._stream = None
