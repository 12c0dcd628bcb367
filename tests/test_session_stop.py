"""A spoken stop in real sessions: every controller (LILAC, LILA, no-language, end-effector,
imitation; tiny runs trained here, the real sentence encoder) drives the simulated arm (MuJoCo +
IK) through the real safety filter and session loop. After "stop" the commanded and the sent twist
are exactly zero at once, the correction in force is dropped, the arm comes to rest, and motion
resumes only after the stick is back at centre or a new utterance is accepted. The same holds when
the stop comes through the terminal console (with undecodable bytes and bidi controls) and through
push-to-talk speech, and a simulated user never says stop on its own.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import threading
import time
import wave
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.evaluation.runner import EpisodeRunner
from lilac_robot.language.reading import says_stop
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.teleop.console import TerminalConsole
from lilac_robot.teleop.factory import build_controller, build_sim_robot
from lilac_robot.teleop.human import DeviceReading, HumanInput
from lilac_robot.teleop.input import InputFinished, ScriptedInput
from lilac_robot.teleop.log import SessionLogWriter, read_session_log
from lilac_robot.teleop.session import run_session
from lilac_robot.teleop.speech import SpeechConsole, level_dbfs
from lilac_robot.users.vocabulary import load_vocabulary

SEED = 2
INSTRUCTION = "put the banana in the basket"
PUSH = np.array([0.8, 0.6])
CENTRE = np.zeros(2)
ZERO = [0.0] * 6


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """RUN/<controller> for every model kind, trained for a few epochs on synthetic episodes."""
    episodes = synthetic_episodes(0, per_task=2, per_correction=2, steps=20)
    root = tmp_path_factory.mktemp("stop-runs")
    for kind in ("lilac", "lila", "nolang", "imitation"):
        train(episodes, TrainConfig(model=kind, epochs=3, hidden_dim=32), root / kind, progress=False)
    return root


def _left_exemplar(controller) -> str:
    index = controller.model.index
    return next(u for u, i in zip(index.utterances, index.intents) if i == "left")


def _session(controller, inputs, tmp_path: Path, name: str) -> list[dict]:
    robot, _ = build_sim_robot(None, SEED, 10.0)
    controller.reset(robot.observe())
    log = SessionLogWriter(tmp_path / f"{name}.jsonl", {"controller": controller.name})
    result = run_session(robot, controller, ScriptedInput(inputs) if isinstance(inputs, list) else inputs, log=log)
    log.close()
    robot.close()
    assert result.outcome == "finished"
    return read_session_log(tmp_path / f"{name}.jsonl").steps


def _speed_m_per_step(steps: list[dict], i: int) -> float:
    """How far the TCP moved during step i (m)."""
    return float(np.linalg.norm(np.subtract(steps[i + 1]["observation"]["ee_position_base"], steps[i]["observation"]["ee_position_base"])))


def _assert_held(steps: list[dict], first: int, last: int) -> None:
    for i in range(first, last + 1):
        assert steps[i]["command"]["twist_base"] == ZERO and steps[i]["sent"]["twist_base"] == ZERO, i
        assert steps[i]["status"]["stopped"] or i == last, i


def _moving(step: dict) -> bool:
    return any(abs(v) > 1e-6 for v in step["command"]["twist_base"])


@pytest.mark.parametrize("name", ["lilac", "lila", "nolang", "endeff"])
def test_a_stop_holds_still_until_the_stick_is_back_at_centre(runs, tmp_path, name):
    controller = build_controller(name, runs)
    say_first = [] if name in ("nolang", "endeff") else [UserInput(utterance=INSTRUCTION)]
    correction = [UserInput(utterance=_left_exemplar(controller))] if name == "lilac" else []
    script = (
        say_first
        + correction
        + [UserInput(z=PUSH)] * 5
        + [UserInput(z=PUSH, utterance="Stop!")]
        + [UserInput(z=PUSH)] * 6
        + [UserInput(z=CENTRE)]
        + [UserInput(z=PUSH)] * 4
    )
    stop_at = len(say_first) + len(correction) + 5
    release_at = stop_at + 7
    steps = _session(controller, script, tmp_path, name)
    assert all(_moving(steps[i]) for i in range(stop_at - 3, stop_at))  # it was moving under the stick
    if name == "lilac":
        assert steps[stop_at]["status"]["correction"] is None and steps[stop_at - 1]["status"]["correction"] is not None  # dropped
    if name != "endeff" and name != "nolang":
        assert steps[stop_at]["parse"]["intent"] == "stop"
    _assert_held(steps, stop_at, release_at)
    moving_speed = _speed_m_per_step(steps, stop_at - 1)
    assert _speed_m_per_step(steps, release_at - 1) < 0.1 * moving_speed  # the arm itself came to rest
    assert all(_moving(steps[i]) for i in range(release_at + 1, len(steps)))  # resumes after the stick was centred
    assert not steps[release_at + 1]["status"]["stopped"]
    if name in ("lilac", "lila"):
        assert steps[release_at + 1]["control_space"]["label"] == f"instruction: {INSTRUCTION}"


def test_lilac_resumes_on_a_new_accepted_utterance_not_a_rejected_one(runs, tmp_path):
    controller = build_controller("lilac", runs)
    left = _left_exemplar(controller)
    script = ([UserInput(utterance=INSTRUCTION)] + [UserInput(z=PUSH)] * 3 + [UserInput(z=PUSH, utterance="don't move")]
              + [UserInput(z=PUSH)] * 2 + [UserInput(z=PUSH, utterance="what is the capital of france")] + [UserInput(z=PUSH)] * 2
              + [UserInput(z=PUSH, utterance=left)] + [UserInput(z=PUSH)] * 3)  # fmt: skip
    steps = _session(controller, script, tmp_path, "lilac-utterance")
    _assert_held(steps, 4, 10)  # the rejected utterance at step 7 released nothing; the new correction at 10 from 11 on
    assert steps[7]["parse"]["accepted"] is False and steps[8]["status"]["stopped"]
    assert steps[10]["parse"]["intent"] == "left" and _moving(steps[11])
    assert steps[11]["control_space"]["label"] == f"correction: {left}"


def test_imitation_stops_and_resumes_only_on_a_new_utterance(runs, tmp_path):
    controller = build_controller("imitation", runs)
    script = (
        [UserInput(utterance=INSTRUCTION)]
        + [UserInput()] * 4
        + [UserInput(utterance="halt")]
        + [UserInput()] * 5
        + [UserInput(utterance=INSTRUCTION)]
        + [UserInput()] * 3
    )
    steps = _session(controller, script, tmp_path, "imitation")
    assert all(_moving(steps[i]) for i in range(1, 5))  # the policy acts on its own
    _assert_held(steps, 5, 11)  # the stick rests at centre all along: only an utterance releases
    assert {steps[i]["command"]["gripper"] for i in range(5, 12)} == {steps[4]["command"]["gripper"]}
    assert steps[11]["parse"]["accepted"] and all(_moving(steps[i]) for i in range(12, 15))


class _Stick:
    """Stands in for a gamepad (no input hardware here): a stick the test deflects."""

    def __init__(self):
        self.z = PUSH

    def read(self):
        return DeviceReading(z=self.z)

    def close(self):
        pass


class _Person:
    """A person at a stick with a console: the stick is deflected except at step `centre_at`; at
    step `say_at`, `say()` makes the console produce a line and the person waits (wall time) for
    the console to deliver it, so it lands at a known step; `first` is typed at step 0."""

    def __init__(self, console, say_at: int, say, centre_at: int, steps: int, first: str | None = None):
        self.stick = _Stick()
        self.human = HumanInput(self.stick, console)
        self.say_at, self.say, self.centre_at, self.steps, self.first = say_at, say, centre_at, steps, first
        self.step = 0

    def poll(self, observation, space):
        if self.step == self.steps:
            raise InputFinished(f"the person stopped after {self.steps} steps")
        self.stick.z = CENTRE if self.step == self.centre_at else PUSH
        if self.step == 0 and self.first is not None:
            user_input = UserInput(utterance=self.first)
        elif self.step == self.say_at:
            self.say()
            deadline = time.monotonic() + 10.0
            while (user_input := self.human.poll(observation, space)).utterance is None:
                assert time.monotonic() < deadline, "the console never delivered the line"
                time.sleep(0.01)
        else:
            user_input = self.human.poll(observation, space)
        self.step += 1
        return user_input

    def close(self):
        self.human.close()


def test_a_stop_typed_with_bad_bytes_and_bidi_controls_stops_the_end_effector_controller(tmp_path):
    read_fd, write_fd = os.pipe()
    reader, writer = os.fdopen(read_fd, "rb"), os.fdopen(write_fd, "wb", buffering=0)
    line = "\u202eST\udcffOP\u202c!\n".encode("utf-8", "surrogateescape")  # a byte that is not UTF-8 inside the word
    person = _Person(TerminalConsole(reader, io.StringIO()), 4, lambda: writer.write(line), centre_at=9, steps=13)
    steps = _session(build_controller("endeff"), person, tmp_path, "console")
    writer.close()
    assert "\u202e" in steps[4]["input"]["utterance"]  # delivered as typed; the reading removed what is not words
    assert all(_moving(steps[i]) for i in range(4))
    _assert_held(steps, 4, 9)
    assert _moving(steps[10])


def test_a_spoken_stop_through_push_to_talk_stops_lilac(runs, tmp_path):
    if shutil.which("espeak-ng") is None:
        pytest.fail("espeak-ng is missing; scripts/setup.sh installs it (it synthesizes the test speech)")
    path = tmp_path / "stop.wav"
    subprocess.run(["espeak-ng", "-w", str(path), "stop"], check=True, capture_output=True)
    with wave.open(str(path)) as wav:
        speech = np.frombuffer(wav.readframes(wav.getnframes()), dtype=np.int16).astype(np.float32) / 32768.0
        rate = wav.getframerate()
    audio = np.concatenate([np.zeros(rate // 2, np.float32), speech, np.zeros(rate, np.float32)])
    audio += np.random.default_rng(0).normal(0.0, 1e-3, len(audio)).astype(np.float32)  # a quiet room

    class StandInTranscriber:
        """No faster-whisper weights exist offline: it checks it got the spoken stretch of audio
        and answers with what espeak-ng was asked to say."""

        def transcribe(self, samples, rate_hz):
            assert 0.1 * rate_hz < len(samples) < 2.0 * rate_hz and level_dbfs(samples) > -40.0
            return " Stop."

    console = SpeechConsole(StandInTranscriber(), rate_hz=rate, out=io.StringIO())

    def speak():  # the person presses push-to-talk and the microphone thread delivers the audio
        console.open_prompt()
        blocks = [audio[i : i + rate // 50] for i in range(0, len(audio), rate // 50)]
        threading.Thread(target=lambda: [console.feed(block) for block in blocks], daemon=True).start()

    person = _Person(console, 5, speak, centre_at=10, steps=14, first=INSTRUCTION)
    steps = _session(build_controller("lilac", runs), person, tmp_path, "speech")
    assert steps[5]["parse"]["intent"] == "stop" and steps[5]["input"]["utterance"] == "Stop."
    assert all(_moving(steps[i]) for i in range(2, 5))
    _assert_held(steps, 5, 10)
    assert _moving(steps[11])


@pytest.mark.parametrize("method", ["lilac", "imitation"])
def test_a_simulated_user_never_says_stop(runs, method):
    vocabulary = load_vocabulary()
    assert not any(says_stop(text) for texts in vocabulary.phrasings.values() for text in texts)
    said, stopped = [], []
    runner = EpisodeRunner({method: runs / method}, vocabulary)

    def watch(info, user, world):
        if info.user_input.utterance:
            said.append(info.user_input.utterance)
        stopped.append(runner.controller(method).status().stopped)

    runner.run(EpisodeSpec(method, "pick-banana", "nominal", "population", 2, 4), on_step=watch)
    assert said and not any(says_stop(text) for text in said) and not any(stopped)
