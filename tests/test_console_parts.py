"""The console's parts without a browser: the page's stick and its staleness timeout, index
changes logged before their step, the control-space glyphs, and bad input as one sentence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lilac_robot.cli import main
from lilac_robot.console.episodes import EpisodeRequest
from lilac_robot.console.parse_view import teach_candidates
from lilac_robot.console.page_input import STICK_TIMEOUT_S, ConsoleInput, PageConsole, PageDevice
from lilac_robot.control.base import ControlSpace
from lilac_robot.errors import UserInputError
from lilac_robot.language.exemplars import Neighbour
from lilac_robot.teleop.display import ARROW_LENGTH_PER_MPS, ROTATION_RADIUS_M, control_space_glyphs
from lilac_robot.teleop.input import InputFinished
from lilac_robot.teleop.log import SessionLogWriter, read_session_log


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_a_stick_the_page_stops_repeating_reads_as_centred_and_buttons_are_read_once():
    clock = Clock()
    device = PageDevice(clock)
    device.set_stick(0.5, float("nan"))
    device.press("gripper_toggle")
    reading = device.read()
    np.testing.assert_array_equal(reading.z, [0.5, 0.0])
    assert reading.pressed == {"gripper_toggle"} and device.read().pressed == frozenset()
    device.set_stick(3.0, -2.0)
    np.testing.assert_array_equal(device.stick, [1.0, -1.0])
    clock.now += STICK_TIMEOUT_S + 1e-3
    np.testing.assert_array_equal(device.stick, [0.0, 0.0])
    with pytest.raises(ValueError):
        device.press("launch")


class _Change:
    def __init__(self, version: int) -> None:
        self.version = version

    def to_json(self) -> dict:
        return {"action": "teach", "version": self.version}


def test_index_changes_are_applied_and_logged_before_the_step_they_take_effect(tmp_path):
    applied = []
    log = SessionLogWriter(tmp_path / "log.jsonl", {"controller": "lilac"})
    console = PageConsole()
    source = ConsoleInput(PageDevice(), console, applied.append, log)
    source.poll(None, None)
    change = _Change(3)
    source.queue_index_change(change)
    console.submit("move left")
    user_input = source.poll(None, None)
    assert applied == [change] and user_input.utterance == "move left"
    source.finish("the proctor stopped the episode")
    with pytest.raises(InputFinished, match="proctor"):
        source.poll(None, None)
    log.close()
    events = read_session_log(tmp_path / "log.jsonl").events
    assert events == [{"type": "index", "step": 1, "action": "teach", "version": 3}]


def test_translations_are_straight_arrows_and_rotations_curved_ones_turning_the_right_way():
    tcp = np.array([0.4, 0.0, 0.3])
    space = ControlSpace(np.array([[0.1, 0, 0, 0, 0, 0.05], [0, 0, 0.01, 0, 0, 0.5]]), "test")
    straight, curved = control_space_glyphs(space, tcp)
    assert not straight.curved and straight.row == 0
    np.testing.assert_allclose(straight.points[-1] - tcp, [ARROW_LENGTH_PER_MPS * 0.1, 0, 0])
    assert curved.curved and curved.row == 1
    np.testing.assert_allclose(np.linalg.norm(curved.points - tcp, axis=1), ROTATION_RADIUS_M)
    np.testing.assert_allclose(curved.points[:, 2], tcp[2])  # a turn about z stays in the horizontal plane
    a, b = curved.points[0] - tcp, curved.points[-1] - tcp
    sweep = math.atan2(np.cross(a, b)[2], a @ b) % (2 * math.pi)
    assert sweep == pytest.approx(math.pi * 0.5)  # 0.5 rad/s sweeps a quarter turn, counterclockwise about +z
    assert control_space_glyphs(None, tcp) == [] and control_space_glyphs(ControlSpace(np.zeros((2, 6)), "still"), tcp) == []


def test_teach_offers_the_three_closest_intents_never_stop():
    parse = type(
        "P",
        (),
        {"intent": "left", "closest": (Neighbour("a", "left", 0.5), Neighbour("b", "twist-left", 0.4), Neighbour("c", "left", 0.3))},
    )()
    assert teach_candidates(parse, ("backward", "left", "right", "twist-left")) == ["left", "twist-left", "backward"]


@pytest.mark.parametrize(
    "request_, message",
    [
        (EpisodeRequest("fly", "lilac"), "unknown task"),
        (EpisodeRequest("pick-banana", "magic"), "unknown controller"),
        (EpisodeRequest("pick-banana", "lilac", condition="upside-down"), "scene condition"),
        (EpisodeRequest("pick-banana", "lilac", seed=-1), "seed"),
        (EpisodeRequest("pick-banana", "lilac", time_limit_s=0), "time limit"),
    ],
)
def test_bad_episode_requests_are_one_sentence(request_, message):
    with pytest.raises(UserInputError, match=message):
        request_.validate()


def test_lilac_console_refuses_bad_options_with_exit_two(tmp_path, capsys):
    assert main(["console", "--task", "fly"]) == 2
    assert main(["console", "--robot", "franka"]) == 2
    assert main(["console", "--rate", "0"]) == 2
    assert main(["console", "--run", str(tmp_path / "missing")]) == 2
    assert main(["console", "--run", str(tmp_path)]) == 2  # a folder without a model
    assert "no trained model" in capsys.readouterr().err
