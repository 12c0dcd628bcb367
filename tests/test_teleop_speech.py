"""Speech input: push-to-talk segmenting on recorded speech, the console feeding the same utterance
path as typing, and the faster-whisper backend's glue and errors.

The speech is real synthesized speech (Debian's espeak-ng, installed by scripts/setup.sh), mixed
into microphone-like noise at a known position, fed in 20 ms blocks as the microphone thread
would. No faster-whisper weights exist offline here, so where text must come out of audio a
stand-in transcriber is used: it checks it received the spoken stretch of audio and answers with
the sentence espeak-ng was asked to say.
"""

from __future__ import annotations

import importlib.util
import io
import shutil
import subprocess
import threading
import time
import wave

import numpy as np
import pytest

from lilac_robot.errors import UserInputError
from lilac_robot.teleop.human import DeviceReading, HumanInput, MergedConsole
from lilac_robot.teleop.speech import (
    WHISPER_RATE_HZ,
    Microphone,
    SegmenterSettings,
    SpeechConsole,
    UtteranceSegmenter,
    WhisperTranscriber,
    check_speech_model_folder,
    level_dbfs,
    load_whisper,
    resample,
)

SENTENCE = "no, a little more to the left. then put it down"
BLOCK_S = 0.02
LEAD_S, TAIL_S = 0.8, 1.5


@pytest.fixture(scope="module")
def spoken(tmp_path_factory) -> tuple[np.ndarray, int]:
    """`SENTENCE` as espeak-ng says it: float samples in [-1, 1] and the sample rate."""
    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed (scripts/setup.sh installs it); it synthesizes the test speech")
    path = tmp_path_factory.mktemp("speech") / "sentence.wav"
    subprocess.run(["espeak-ng", "-w", str(path), SENTENCE], check=True, capture_output=True)
    with wave.open(str(path)) as wav:
        assert wav.getnchannels() == 1 and wav.getsampwidth() == 2
        samples = np.frombuffer(wav.readframes(wav.getnframes()), dtype=np.int16) / 32768.0
        return samples.astype(np.float32), wav.getframerate()


def _recording(spoken, noise_dbfs=-60.0, seed=0) -> tuple[np.ndarray, int, float, float]:
    """Noise, the sentence from LEAD_S on, noise for TAIL_S: (samples, rate, speech start s, speech end s)."""
    speech, rate = spoken
    voiced = np.flatnonzero(np.abs(speech) > 0.01)
    start_s, end_s = LEAD_S + voiced[0] / rate, LEAD_S + voiced[-1] / rate
    noise = np.random.default_rng(seed).normal(0.0, 10 ** (noise_dbfs / 20), round((LEAD_S + TAIL_S) * rate) + len(speech))
    audio = noise.astype(np.float32)
    lead = round(LEAD_S * rate)
    audio[lead : lead + len(speech)] += speech
    return audio, rate, start_s, end_s


def _blocks(audio, rate):
    n = round(BLOCK_S * rate)
    return [audio[i : i + n] for i in range(0, len(audio), n)]


@pytest.mark.parametrize("noise_dbfs", [-60.0, -40.0])
def test_the_whole_sentence_is_one_utterance_cut_close_to_the_speech(spoken, noise_dbfs):
    audio, rate, start_s, end_s = _recording(spoken, noise_dbfs)
    settings = SegmenterSettings()
    segmenter = UtteranceSegmenter(rate, settings)
    heard, fed_s = None, 0.0
    for block in _blocks(audio, rate):
        fed_s += len(block) / rate
        if (heard := segmenter.feed(block)) is not None:
            break
    assert heard is not None and heard.rate_hz == rate
    # The pauses between words and at the comma and full stop did not end it; the trailing
    # silence did, end_silence_s after the last word.
    assert end_s + settings.end_silence_s - 0.05 <= fed_s <= end_s + settings.end_silence_s + 0.2
    # It starts up to pre_roll_s before the first sound and ends up to pre_roll_s after the last.
    cut_start_s = _find(audio, heard.samples) / rate
    cut_end_s = cut_start_s + heard.duration_s
    assert start_s - settings.pre_roll_s - 0.05 <= cut_start_s <= start_s + 0.05
    assert end_s - 0.05 <= cut_end_s <= end_s + settings.pre_roll_s + 0.05


def _find(audio, piece):
    """Index where `piece` starts inside `audio` (exact copy)."""
    first = np.flatnonzero(audio == piece[0])
    return int(next(i for i in first if np.array_equal(audio[i : i + len(piece)], piece)))


def test_silence_times_out_empty_and_a_monologue_is_cut_at_the_maximum():
    rate = WHISPER_RATE_HZ
    quiet = np.random.default_rng(1).normal(0.0, 1e-3, rate * 3).astype(np.float32)
    segmenter = UtteranceSegmenter(rate, SegmenterSettings(listen_timeout_s=2.0))
    results = [segmenter.feed(block) for block in _blocks(quiet, rate)]
    heard = next(r for r in results if r is not None)
    assert heard.duration_s == 0.0 and results.index(heard) == round(2.0 / BLOCK_S) - 1

    t = np.arange(rate * 5) / rate
    talking = np.concatenate([quiet[: rate // 2], 0.3 * np.sin(2 * np.pi * 220 * t)]).astype(np.float32)  # a breath, then never a pause
    segmenter = UtteranceSegmenter(rate, SegmenterSettings(max_utterance_s=3.0))
    heard = next(h for h in map(segmenter.feed, _blocks(talking, rate)) if h is not None)
    assert heard.duration_s == pytest.approx(3.0, abs=BLOCK_S)
    assert level_dbfs(heard.samples[-2 * rate :]) == pytest.approx(20 * np.log10(0.3 / np.sqrt(2)), abs=0.1)  # the tone
    assert level_dbfs(heard.samples[: rate // 10]) < -50.0  # after pre_roll_s of the quiet breath


class _StandInTranscriber:
    """Stand-in for a faster-whisper model (no weights offline here): checks the audio it gets
    holds the spoken stretch and answers with the sentence espeak-ng was asked to say."""

    def __init__(self, speech_s):
        self.speech_s = speech_s
        self.calls = []
        self.release = threading.Event()

    def transcribe(self, samples, rate_hz):
        self.calls.append((len(samples) / rate_hz, level_dbfs(samples)))
        self.release.wait(5.0)  # transcription takes a while: the robot must hold still meanwhile
        return f"  {SENTENCE}\n"


class _StillPad:
    """A device whose stick is pushed and whose correction button is pressed when asked."""

    def __init__(self):
        self.press = False

    def read(self):
        pressed = frozenset({"new_correction"}) if self.press else frozenset()
        self.press = False
        return DeviceReading(z=np.array([0.0, 1.0]), pressed=pressed)

    def close(self):
        pass


class _NoTyping:
    prompting = False

    def open_prompt(self):
        raise AssertionError("the prompt opens the speech console, not the typed one")

    def take_utterance(self):
        return None

    def close(self):
        pass


def _wait(condition, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_push_to_talk_holds_the_robot_still_and_yields_the_transcript_as_the_utterance(spoken):
    audio, rate, start_s, end_s = _recording(spoken)
    transcriber = _StandInTranscriber(end_s - start_s)
    speech = SpeechConsole(transcriber, rate_hz=rate, out=io.StringIO())
    pad = _StillPad()
    source = HumanInput(pad, MergedConsole(speech, _NoTyping()))
    blocks = _blocks(audio, rate)

    for block in blocks[:10]:  # talking before the button is ignored
        speech.feed(block)
    first = source.poll(None, None)
    assert first.utterance is None and first.z.tolist() == [0.0, 1.0]

    pad.press = True
    pressed = source.poll(None, None)
    assert speech.prompting and pressed.z.tolist() == [0.0, 0.0]  # listening: no motion
    for block in blocks:
        speech.feed(block)
    _wait(lambda: transcriber.calls)
    assert source.poll(None, None).z.tolist() == [0.0, 0.0]  # transcribing: still no motion
    transcriber.release.set()
    _wait(lambda: not speech._texts.empty())
    spoken_input = source.poll(None, None)
    assert spoken_input.utterance == SENTENCE  # whitespace normalised, like a typed line
    assert spoken_input.z.tolist() == [0.0, 1.0] and not speech.prompting
    ((duration_s, level),) = transcriber.calls
    assert end_s - start_s <= duration_s <= end_s - start_s + 0.45 and level > -35.0
    assert source.poll(None, None).utterance is None  # delivered once
    speech.close()


def test_nothing_said_cancels_the_prompt_without_an_utterance():
    out = io.StringIO()
    speech = SpeechConsole(_StandInTranscriber(0.0), settings=SegmenterSettings(listen_timeout_s=0.5), out=out)
    speech.open_prompt()
    for block in _blocks(np.zeros(WHISPER_RATE_HZ, dtype=np.float32), WHISPER_RATE_HZ):
        speech.feed(block)
    _wait(lambda: not speech._texts.empty())
    assert speech.take_utterance() is None and not speech.prompting
    assert "heard nothing" in out.getvalue()
    speech.close()


class _StandInWhisperModel:
    """Stand-in for faster_whisper.WhisperModel (no weights offline): records what it is given
    and returns segments the way faster-whisper does (a lazy iterator of objects with .text)."""

    class _Segment:
        def __init__(self, text):
            self.text = text

    def __init__(self):
        self.audio = None
        self.options = None

    def transcribe(self, audio, **options):
        self.audio, self.options = audio, options
        return (self._Segment(t) for t in (" no, to the", " left")), None


def test_whisper_backend_gets_16_khz_float32_and_joins_segment_texts(spoken):
    samples, rate = spoken
    model = _StandInWhisperModel()
    text = WhisperTranscriber(model).transcribe(samples, rate)
    assert text == "no, to the left"
    assert model.audio.dtype == np.float32 and len(model.audio) == round(len(samples) / rate * WHISPER_RATE_HZ)
    assert model.options["language"] == "en"
    # Linear resampling keeps the signal: same level, same samples at common instants.
    assert level_dbfs(model.audio) == pytest.approx(level_dbfs(samples), abs=0.3)
    np.testing.assert_allclose(
        resample(samples, rate, WHISPER_RATE_HZ)[::160],
        np.interp(np.arange(0, len(model.audio), 160) / WHISPER_RATE_HZ, np.arange(len(samples)) / rate, samples),
        atol=1e-6,
    )


def test_a_missing_model_or_package_is_one_sentence(tmp_path):
    with pytest.raises(UserInputError, match="is not a folder"):
        check_speech_model_folder(tmp_path / "nowhere")
    with pytest.raises(UserInputError, match="holds no model.bin"):
        check_speech_model_folder(tmp_path)
    (tmp_path / "model.bin").write_bytes(b"not a model")
    if importlib.util.find_spec("faster_whisper") is None:  # as here: the optional extra is not installed
        expected = (
            r"needs the faster-whisper package, which is not installed; install the speech extra with pip install 'lilac-robot\[speech\]'"
        )
    else:
        expected = "could not load the faster-whisper model"
    with pytest.raises(UserInputError, match=expected) as error:
        load_whisper(tmp_path)
    assert len(str(error.value).splitlines()) == 1


def test_no_usable_microphone_is_one_sentence():
    try:
        microphone = Microphone(lambda block: None)
    except UserInputError as error:  # no sounddevice, no PortAudio (as here) or no input device
        assert len(str(error).splitlines()) == 1
        assert any(part in str(error) for part in ("sounddevice package", "PortAudio library", "no usable microphone"))
    else:
        microphone.close()
        pytest.skip("this machine has a working microphone, so there is no error to check")
