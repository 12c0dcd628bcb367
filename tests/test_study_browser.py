"""`lilac study run` (a real subprocess serving the browser console) in headless Chromium (Debian's,
through the playwright client): the proctor starts practice and ends it early, starts a trial from the Study panel, the trial runs on the
session loop in MuJoCo and is scored by the task, then the participant fills in the questionnaire
on the page (a 7-point item, a 0-100 slider, free text); its answers land in the study record.

End-effector control only (no model to train).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from lilac_robot.console.browser import CHROMIUM, chromium_page, field, free_port
from lilac_robot.study.record import StudyFolder
from lilac_robot.teleop.log import read_session_log

pytestmark = [
    pytest.mark.xdist_group("browser"),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium (scripts/setup.sh installs it)"),
]

PROTOCOL = """\
[study]
name = "questionnaire on the page"
participants = 1
conditions = ["endeff"]
practice_seconds = 30
trial_seconds = 2
control_rate_hz = 5.0

[questionnaire]
items = ["ease"]
[[questionnaire.custom]]
key = "workload"
prompt = "How much work was it? (0: none, 100: very much)"
scale = "tlx"
[[questionnaire.custom]]
key = "comments"
prompt = "Anything else?"
scale = "text"
"""


def start_study_run(protocol: Path, study: Path, participant: str, timeout_s: float = 120.0) -> tuple[subprocess.Popen, str]:
    """`lilac study run` as a subprocess, once its page is served: (the process, the page's URL)."""
    port = free_port()
    command = [sys.executable, "-m", "lilac_robot.cli", "study", "run", str(protocol), "--participant", participant, "--out", str(study),
               "--port", str(port), "--light"]  # fmt: skip
    environment = dict(os.environ, MUJOCO_GL="egl", HF_HUB_OFFLINE="1", PYTHONFAULTHANDLER="1")  # SIGABRT dumps every thread
    # As a terminal's Ctrl-C finds it: a runner started in the background (nohup, `cmd &`) hands
    # its children SIGINT ignored, and the interrupted study would then run on (tests/test_generate.py).
    process = subprocess.Popen(command, env=environment, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"lilac study run exited early: {process.stderr.read()}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=5):
                return process, f"http://127.0.0.1:{port}"
        except OSError:
            time.sleep(0.2)
    process.kill()
    process.wait()
    raise AssertionError("lilac study run never served its page")


def wait_exit(process: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Wait for `process` to exit; one still running after `timeout_s` is made to dump every
    thread's stack (SIGABRT, faulthandler) and the test fails with that dump, so a hang says where."""
    try:
        process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)
        process.wait(30)
        raise AssertionError(
            f"lilac study run did not exit within {timeout_s:g} s; its threads:\n{process.stderr.read()[-20000:]}"
        ) from None


def end(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.kill()
        process.wait()


def test_the_proctor_steps_through_and_the_questionnaire_answers_land_in_the_record(tmp_path: Path) -> None:
    protocol = tmp_path / "protocol.toml"
    protocol.write_text(PROTOCOL, encoding="utf-8")
    study_path = tmp_path / "study"
    process, url = start_study_run(protocol, study_path, "P01")
    try:
        with chromium_page(url) as page:
            page.get_by_text("participant P01", exact=False).first.wait_for()
            assert page.get_by_role("button", name="Start episode").count() == 0  # no free episodes during a study
            page.get_by_role("button", name="Start practice").click(no_wait_after=True)
            page.get_by_role("button", name="End practice").click(no_wait_after=True)  # waits until practice runs (the button enabled)
            page.get_by_role("button", name="Start trial").click(no_wait_after=True)
            page.screenshot(path=str(tmp_path / "study-panel.png"))
            print(f"screenshot: {tmp_path / 'study-panel.png'}")
            page.get_by_role("button", name="Start questionnaire").click(no_wait_after=True)  # enabled once the trial has ended
            dialog = page.get_by_role("dialog")
            dialog.get_by_text("How much work was it?", exact=False).wait_for()
            dialog.get_by_role("button", name="Submit").click(no_wait_after=True)  # nothing answered yet: refused
            dialog.get_by_text("Please answer", exact=False).wait_for()
            assert not (study_path / "participants" / "P01" / "1-endeff" / "questionnaire.json").exists()
            dialog.get_by_role("button", name="6", exact=True).click(no_wait_after=True)
            dialog.get_by_text("ease ✓ 6").wait_for()
            dialog.locator(".mantine-NumberInput-root input").fill("15")  # the number box beside the slider
            page.keyboard.press("Enter")
            dialog.get_by_text("workload ✓").wait_for()
            assert dialog.get_by_role("slider").get_attribute("aria-valuenow") == "15"
            field(page, "comments").fill("the stick felt slow")
            dialog.get_by_role("button", name="Submit").click(no_wait_after=True)
            wait_exit(process)
    finally:
        end(process)
    assert process.returncode == 0, process.stderr.read()
    assert "participant P01 finished" in process.stderr.read()
    participant = StudyFolder.read(study_path).participant("P01")
    record = participant.read("1-endeff/questionnaire")
    assert record["answers"] == {"ease": 6, "workload": 15.0, "comments": "the stick felt slow"}
    assert record["answered_by"] == "participant"
    trial = participant.read(next(s.name for s in participant.schedule if s.kind == "trial"))
    assert trial["scored_by"] == "task" and trial["measures"]["time_s"] == pytest.approx(2.0, abs=0.21)
    log = read_session_log(participant.log_path(trial["step"]))
    assert log.header["input"] == "console" and log.header["study"]["participant"] == "P01" and log.header["study"]["simulated"] is False
    assert participant.next_step() is None
    practice = participant.read("1-endeff/practice")
    assert practice["ended_by"] == "proctor" and practice["episodes"] == ["1-endeff/practice-1"] and practice["practice_s"] < 30
    practised = participant.read("1-endeff/practice-1")
    assert "success" not in practised and practised["measures"]["outcome"] == "finished"  # logged, not scored
    assert read_session_log(participant.log_path("1-endeff/practice-1")).header["study"]["kind"] == "practice"
    assert sorted(p.name for p in study_path.iterdir()) == [
        ".lilac-robot-output.json",
        ".lock",
        "participants",
        "protocol.toml",
        "study.json",
    ]


def test_a_study_interrupted_mid_trial_resumes_at_that_trial(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) during a trial: exit 130, the trial unrecorded; the next `lilac study run`
    sets its log aside, runs the trial again and goes on, the participant enrolled once."""
    protocol = tmp_path / "protocol.toml"
    protocol.write_text('[study]\nconditions = ["endeff"]\npractice_seconds = 0\ntrial_seconds = 4\ncontrol_rate_hz = 5.0\n'
                        '[questionnaire]\nitems = []\n[[questionnaire.custom]]\nkey = "comments"\nprompt = "Anything else?"\nscale = "text"\n',
                        encoding="utf-8")  # fmt: skip
    study_path = tmp_path / "study"
    folder = study_path / "participants" / "P03" / "1-endeff"
    process, url = start_study_run(protocol, study_path, "P03")
    try:
        with chromium_page(url) as page:
            page.get_by_role("button", name="Start trial").click(no_wait_after=True)
            deadline = time.monotonic() + 60
            while not any(log.read_text().count("\n") >= 4 for log in folder.glob("trial-*.jsonl")):  # header and 3 steps: the trial runs
                assert time.monotonic() < deadline, "the trial never got under way"
                time.sleep(0.02)
            process.send_signal(signal.SIGINT)
            wait_exit(process)
    finally:
        end(process)
    assert process.returncode == 130, process.stderr.read()
    (interrupted,) = folder.glob("trial-*.jsonl")
    assert not interrupted.with_suffix(".json").exists() and read_session_log(interrupted).end["reason"] == "the console was closed"

    process, url = start_study_run(protocol, study_path, "P03")
    try:
        with chromium_page(url) as page:
            page.get_by_role("button", name="Start trial").click(no_wait_after=True)
            page.get_by_role("button", name="Start questionnaire").click(no_wait_after=True)
            page.get_by_role("dialog").get_by_role("button", name="Submit").click(no_wait_after=True)
            wait_exit(process)
    finally:
        end(process)
    assert process.returncode == 0, process.stderr.read()
    participant = StudyFolder.read(study_path).participant("P03")
    assert [p.id for p in StudyFolder.read(study_path).participants()] == ["P03"] and participant.index == 0
    trial = participant.read(f"1-endeff/{interrupted.stem}")
    assert trial["measures"]["time_s"] == pytest.approx(4.0, abs=0.21)  # the whole trial, run again
    (aside,) = (study_path / "participants" / "P03" / "aborted").iterdir()
    assert read_session_log(aside).end["reason"] == "the console was closed"  # kept, never scored
    assert participant.next_step() is None
