"""The browser console in real headless Chromium (Debian's, through the playwright client), against
a real console server: the MuJoCo scene, a small LILAC run trained here on synthetic episodes, the
real sentence encoder, the session loop with its safety filter and real session logs.

One browser and one console for the module. Screenshots are saved as artifacts in a pytest temporary
folder whose path each test prints. The browser renders WebGL in software (no GPU), so the console
runs with `light=True` (the arm drawn from its collision hulls) and waits are generous.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lilac_robot.console.app import ConsoleApp
from lilac_robot.console.browser import CHROMIUM, chromium_page, free_port, say
from lilac_robot.console.episodes import ConsoleSettings, EpisodeRequest
from lilac_robot.language.teaching import IndexVersions
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.teleop.log import read_session_log
from lilac_robot.teleop.replay import replay_session
from lilac_robot.data.expert import ScriptedExpert
from lilac_robot.users.decisions import best_joystick, progress, twist_weights

pytestmark = [
    pytest.mark.xdist_group("browser"),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium (scripts/setup.sh installs it)"),
]

# 5 Hz: the page (its script, viser's 50 ms throttle, a busy software-rendering browser) delivers
# most inputs within a control period.
RATE_HZ = 5.0
INSTRUCTION = "put the banana in the basket"
REJECTED = "could you scoot it leftwards a smidge"


def wait_until(predicate: Callable[[], Any], timeout_s: float = 60.0, what: str = "the condition") -> Any:
    """Poll `predicate` until it returns something truthy (returned), else fail after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


class Steps:
    """Every step the console's episodes run, as the session loop reports them."""

    def __init__(self, app: ConsoleApp) -> None:
        self.infos: list[Any] = []
        app.on("step", lambda info, controller: self.infos.append(info))

    def since(self, count: int) -> list[Any]:
        return self.infos[count:]


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("console-screenshots")
    print(f"console screenshots: {folder}")
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("console-run") / "lilac"
    train(
        synthetic_episodes(0, per_task=2, per_correction=2, steps=20),
        TrainConfig(model="lilac", epochs=3, hidden_dim=32),
        out,
        progress=False,
    )
    return out


@pytest.fixture(scope="module")
def console(run_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("console")
    runs = root / "runs"
    runs.mkdir()
    shutil.copytree(run_dir, runs / "lilac")  # RUN/<kind>: the page offers lilac and endeff
    app = ConsoleApp(ConsoleSettings(run=runs, log_dir=root / "sessions", control_rate_hz=RATE_HZ), port=free_port(), light=True)
    steps = Steps(app)
    try:
        with chromium_page(app.url) as page:
            yield app, page, steps, runs
    finally:
        app.close()


def shot(page, artifacts: Path, name: str) -> Path:
    path = artifacts / f"{name}.png"
    page.screenshot(path=str(path))
    print(f"screenshot: {path}")
    return path


def end_episode(app: ConsoleApp) -> Any:
    app.stop_episode()
    outcome = app.wait_episode(30.0)
    assert outcome is not None, "the episode did not end"
    return outcome


def test_the_page_shows_the_scene_and_the_pad_moves_the_tcp(console, artifacts):
    app, page, steps, _ = console
    assert app.methods == ("lilac", "endeff")
    assert page.locator("canvas").count() >= 2  # the WebGL scene and the pad
    app.start_episode(EpisodeRequest("pick-banana", "endeff", seed=0))
    wait_until(lambda: len(steps.infos) > 3, what="the episode's first steps")
    start = steps.infos[-1].next_observation.ee_position_base.copy()
    count = len(steps.infos)
    pad = page.locator("#lilac-pad").bounding_box()
    centre_x, centre_y = pad["x"] + pad["width"] / 2, pad["y"] + pad["height"] / 2
    page.mouse.move(centre_x, centre_y)
    page.mouse.down()
    page.mouse.move(centre_x + 0.4 * pad["width"], centre_y, steps=4)  # stick right: +z_0
    pushed = wait_until(lambda: [i for i in steps.since(count) if i.user_input.z[0] > 0.5], what="the pad's stick at the robot")
    wait_until(lambda: len(steps.infos) > count + len(pushed) + 8, what="steps with the stick held")
    shot(page, artifacts, "1-pad-held")
    page.mouse.up()
    moved = steps.infos[-1].next_observation.ee_position_base - start
    assert np.linalg.norm(moved) > 0.02, f"the TCP moved only {moved} m"
    wait_until(lambda: np.allclose(steps.infos[-1].user_input.z, 0.0), what="the stick back at centre after release")
    outcome = end_episode(app)
    assert outcome.outcome == "finished" and outcome.reason == "the proctor stopped the episode"
    assert read_session_log(outcome.log_path).header["input"] == "console"


def test_an_utterance_shows_its_parse_and_the_arrows_take_the_corrections_space(console, artifacts):
    app, page, steps, _ = console
    app.start_episode(EpisodeRequest("pick-banana", "lilac", seed=1))
    wait_until(lambda: app.episodes.running, what="the episode")
    say(page, INSTRUCTION)
    wait_until(
        lambda: "Understood" in app.page.understood.content and "pick-banana" in app.page.understood.content, what="the instruction's parse"
    )
    page.get_by_text("Understood", exact=False).first.wait_for()  # the parse reached the page
    arrows_before = np.array(app.scene._arrows.points)
    count = len(steps.infos)
    say(page, "move to the left")
    wait_until(lambda: "**left**" in app.page.understood.content, what="the correction's parse")
    assert page.get_by_text("exemplar", exact=False).count() >= 1
    wait_until(lambda: any(i.user_input.utterance == "move to the left" for i in steps.since(count)), what="the correction at the robot")
    wait_until(lambda: app.episodes.controller("lilac").status().correction == "move to the left", what="the correction in force")
    time.sleep(0.5)
    controller = app.episodes.controller("lilac")
    observation = steps.infos[-1].next_observation
    space = controller.control_space(observation)
    assert space.label == "correction: move to the left"
    arrows = np.array(app.scene._arrows.points)
    assert not np.allclose(arrows, arrows_before)  # redrawn for the new space
    shot(page, artifacts, "2-correction")
    outcome = end_episode(app)
    log = read_session_log(outcome.log_path)
    parses = [s["parse"] for s in log.steps if s["parse"] is not None]
    assert [p["intent"] for p in parses] == ["pick-banana", "left"]
    assert replay_session(log).identical


def test_teaching_a_rejected_phrase_from_the_page_makes_it_understood(console, artifacts):
    app, page, steps, runs = console
    app.start_episode(EpisodeRequest("pick-banana", "lilac", seed=2))
    wait_until(lambda: app.episodes.running, what="the episode")
    say(page, INSTRUCTION)
    wait_until(lambda: "pick-banana" in app.page.understood.content, what="the instruction's parse")
    say(page, REJECTED)
    wait_until(lambda: "Not understood" in app.page.understood.content, what="the rejection")
    page.get_by_text("Not understood", exact=False).first.wait_for()
    teach = page.get_by_role("button", name="meant: left")
    teach.wait_for()
    shot(page, artifacts, "3a-rejected")
    teach.click(no_wait_after=True)
    wait_until(lambda: "Taught" in app.page.teach_result.content, what="the teaching")
    assert IndexVersions(runs / "lilac").current == 1
    count = len(steps.infos)
    say(page, REJECTED)
    wait_until(lambda: "taught phrase" in app.page.understood.content, what="the taught phrase understood")
    page.get_by_text("taught phrase", exact=False).first.wait_for()
    shot(page, artifacts, "3b-taught")
    taught = [i for i in steps.since(count) if i.user_input.utterance == REJECTED]
    assert taught
    outcome = end_episode(app)
    log = read_session_log(outcome.log_path)
    index_events = [e for e in log.events if e["type"] == "index"]
    assert [(e["action"], e["version"], e["intent"]) for e in index_events] == [("teach", 1, "left")]
    said_again = [s for s in log.steps if s["input"]["utterance"] == REJECTED]
    assert [s["parse"]["accepted"] for s in said_again] == [False, True]
    assert said_again[1]["parse"]["taught"] == REJECTED
    assert replay_session(log).identical  # the replay puts version 1 in force at the same step
    # Undo from the page puts the trained index back.
    page.get_by_role("button", name="Undo teaching").click(no_wait_after=True)
    wait_until(lambda: "Undone" in app.page.teach_result.content, what="the undo")
    assert IndexVersions(runs / "lilac").current == 0
    say(page, REJECTED)
    wait_until(lambda: "Not understood" in app.page.understood.content, what="the phrase rejected again")


def test_utterances_and_button_clicks_reach_the_robot_while_the_stick_streams(console):
    """viser sends a panel's GUI messages through one sender that keeps only the latest of each
    50 ms window; with the stick re-sent every 5 ms, a typed text, a form's submit or a button's
    click that viser sent itself would be replaced before it left the page. Every utterance said
    and every Drive button clicked must still reach the robot, once each and in order."""
    app, page, steps, _ = console
    app.start_episode(EpisodeRequest("pick-banana", "endeff", seed=3))
    wait_until(lambda: app.episodes.running and steps.infos, what="the episode's first steps")
    count = len(steps.infos)
    page.evaluate("() => { window.lilacStream = setInterval(() => window.lilacConsole.setStick(0, 0), 5); }")
    try:
        said = ["move to the left", "a bit higher", "no, to the right"]
        for text in said:
            say(page, text)
        for _ in range(2):
            page.get_by_role("button", name="Mode", exact=True).click(no_wait_after=True)
        wait_until(
            lambda: [i.user_input.utterance for i in steps.since(count) if i.user_input.utterance] == said, what="the three utterances"
        )
        wait_until(lambda: sum(i.user_input.cycle_mode for i in steps.since(count)) == 2, what="the two mode presses")
        page.get_by_role("button", name="Stop", exact=True).click(no_wait_after=True)
        outcome = app.wait_episode(30.0)
    finally:
        page.evaluate("() => clearInterval(window.lilacStream)")
    assert outcome is not None and outcome.outcome == "stopped", outcome
    log = read_session_log(outcome.log_path)
    assert [s["input"]["utterance"] for s in log.steps if s["input"]["utterance"]] == said
    assert sum(s["input"]["cycle_mode"] for s in log.steps) == 2


class ScriptedStick:
    """A closed-loop script for the stick and buttons of end-effector control, as a careful person
    would use them through a laggy page: from the latest observation, the scripted expert's twist
    (`data.expert.ScriptedExpert`) is reproduced as well as the mode in force allows (z by
    `users.decisions.best_joystick`); the mode is cycled when another mode seen offers clearly more
    progress (or to look at one not seen yet when this one offers little), and the gripper pressed
    when the expert's gripper differs from the one commanded. A press is made only once the last
    one has reached the robot, and the stick rests until a mode change has, so no input is ever
    meant for a state the robot is no longer in, however late the page delivers it. The stick is
    held at `GAIN` of what the expert's twist asks for: on a busy machine the page delivers it a
    period or two late, and at the expert's full speed the banana met the basket's rim."""

    MARGIN = 0.2
    GAIN = 0.6

    def __init__(self) -> None:
        self.expert = ScriptedExpert("pick-banana", RATE_HZ)
        self.weights = twist_weights()
        self.bases: dict[str, np.ndarray] = {}
        self.cycling_from: str | None = None
        self.started = False

    def decide(self, info: Any, space: Any, presses_in_flight: set[str]) -> tuple[np.ndarray, list[str]]:
        observation = info.next_observation
        if not self.started:
            self.expert.reset(info.observation)
            self.started = True
        command = self.expert.act(observation)
        presses = []
        if "gripper_toggle" not in presses_in_flight and (command.gripper > 0.5) != (info.command.gripper > 0.5):
            presses.append("gripper_toggle")
        label = space.label
        self.bases.setdefault(label, np.asarray(space.basis_twist_base, dtype=float))
        if self.cycling_from is not None:
            if label == self.cycling_from or "cycle_mode" in presses_in_flight:
                return np.zeros(2), presses  # the mode change is on its way
            self.cycling_from = None
        want = np.asarray(command.twist_base, dtype=float)
        offered = {
            name: progress(basis.T @ best_joystick(basis, want, self.weights), want, self.weights) for name, basis in self.bases.items()
        }
        best = max(offered, key=offered.get)
        unexplored = len(self.bases) < 3 and offered[label] < 0.3
        if (best != label and offered[best] > offered[label] + self.MARGIN) or unexplored:
            self.cycling_from = label
            return np.zeros(2), presses + ["cycle_mode"]
        return self.GAIN * best_joystick(self.bases[label], want, self.weights), presses


def test_a_pick_banana_episode_driven_from_the_page_succeeds_and_replays(console, artifacts):
    """A scripted stick (`ScriptedStick`) decides the stick and the buttons from the latest
    observation; the test puts them into the page (the stick and the presses through the page
    script, as the pad, the keyboard and a gamepad send them), so everything reaches the robot
    through the browser. The end-effector controller takes no language but a stop: the
    instruction typed at the start is logged and replayed, and moves nothing."""
    app, page, steps, _ = console
    script = ScriptedStick()
    controller = app.episodes.controller("endeff")
    app.start_episode(EpisodeRequest("pick-banana", "endeff", seed=0))
    say(page, "pick up the banana and put it in the basket")
    in_flight: dict[str, int] = {}  # button -> number of steps when its press was sent
    deadline = time.monotonic() + 300.0
    while app.episodes.running and time.monotonic() < deadline:
        if not steps.infos:
            time.sleep(0.02)
            continue
        for name, sent_at in list(in_flight.items()):
            if any(getattr(i.user_input, name) for i in steps.since(sent_at)):
                del in_flight[name]  # it reached the controller
        info = steps.infos[-1]
        z, presses = script.decide(info, controller.control_space(info.next_observation), set(in_flight))
        for name in presses:
            in_flight[name] = len(steps.infos)
        page.evaluate(
            "([x, y, presses]) => { presses.forEach((name) => window.lilacConsole.press(name)); window.lilacConsole.setStick(x, y); }",
            [float(z[0]), float(z[1]), presses],
        )
        time.sleep(0.5 / RATE_HZ)
    shot(page, artifacts, "4-episode-end")
    outcome = app.wait_episode(30.0)
    assert outcome is not None and outcome.outcome == "done", outcome
    assert outcome.success, outcome
    log = read_session_log(outcome.log_path)
    assert log.end["task"]["success"] is True
    assert any(s["input"]["utterance"] for s in log.steps)
    assert sum(s["input"]["gripper_toggle"] for s in log.steps) >= 1
    report = replay_session(log)
    assert report.identical and report.commands_compared == len(log.steps), report


def test_screenshots_were_saved(artifacts):
    names = sorted(p.name for p in artifacts.glob("*.png"))
    assert names == ["1-pad-held.png", "2-correction.png", "3a-rejected.png", "3b-taught.png", "4-episode-end.png"]
    assert all((artifacts / n).stat().st_size > 10_000 for n in names)
