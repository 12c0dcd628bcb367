"""A person's takeovers (HG-DAgger) end to end with real components: the takeover button through the
human input path, a real session in MuJoCo behind the safety filter, the recording labelled by the
steps the person drove, and `lilac teleop`'s refusals."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.control.takeover import TakeoverController
from lilac_robot.data.dataset import EpisodeWriter, read_episodes
from lilac_robot.models.samples import supervised_steps
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.recording import EpisodeRecorder
from lilac_robot.teleop.session import run_session
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.scene import World

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}


def test_a_takeover_session_records_an_episode_that_trains_only_on_the_persons_steps(tmp_path) -> None:
    """End-effector control stands in for the model under test (both drive the real arm alike);
    the person takes over for 5 steps, forward at full stick, then hands back."""
    robot = SafetyFilter(SimRobot(World(1), task="pick-banana"))
    start = robot.reset(1)
    controller = TakeoverController(EndEffectorController(), EndEffectorController())
    controller.reset(start)
    forward = UserInput(z=np.array([0.0, 1.0]))
    script = [forward] * 3 + [UserInput(takeover=True)] + [forward] * 5 + [UserInput(takeover=True)] + [forward] * 2
    recorder = EpisodeRecorder()
    run_session(robot, controller, ScriptedInput(script), on_step=recorder.record)
    assert recorder.intervened == [False] * 4 + [True] * 5 + [False] * 3

    episode = recorder.takeover_episode("put the banana in the basket", "pick-banana", 10.0, 1, {"session_log": "s.jsonl"})
    assert episode is not None and episode.labels == "intervention"
    with EpisodeWriter(tmp_path / "takeovers", TRACKED_OBJECTS) as writer:
        writer.write(episode)
    (read,) = read_episodes(tmp_path / "takeovers")
    assert read.intervened.tolist() == [False] * 4 + [True] * 5 + [False] * 4  # the final observation row is no step
    kept = supervised_steps(read)
    assert kept.sum() == 5
    np.testing.assert_allclose(read.actions_ee_delta[kept, 0], 0.01, atol=0.003)  # 0.1 m/s forward for 0.1 s


def test_no_takeover_records_nothing() -> None:
    robot = SafetyFilter(SimRobot(World(1)))
    start = robot.reset(1)
    controller = TakeoverController(EndEffectorController(), EndEffectorController())
    controller.reset(start)
    recorder = EpisodeRecorder()
    run_session(robot, controller, ScriptedInput([UserInput(z=np.array([1.0, 0.0]))] * 3), on_step=recorder.record)
    assert recorder.takeover_episode("put the banana in the basket", "pick-banana", 10.0, 1) is None


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controller", "endeff", "--takeover"], "use it with --controller lilac, lila or nolang"),
        (["--controller", "endeff", "--record-takeovers", "takeovers"], "add --takeover"),
    ],
)
def test_teleop_refuses_takeovers_that_cannot_work(tmp_path, args: list[str], message: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "lilac_robot.cli", "teleop", *args], capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=120
    )
    assert result.returncode == 2 and message in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_takeover_button_reaches_the_controller_from_a_gamepad(monkeypatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from sdl_pad import attached_virtual_pad

    from lilac_robot.teleop.gamepad import PRESETS, Gamepad
    from lilac_robot.teleop.human import HumanInput

    with attached_virtual_pad() as (sdl, handle, _):
        source = HumanInput(Gamepad(), None)
        sdl.SDL_JoystickSetVirtualButton(handle, PRESETS["xbox"].buttons["takeover"], 1)
        sdl.SDL_JoystickUpdate()
        pressed = source.poll(None, None)
        source.close()
    assert pressed.takeover and not pressed.stop and not pressed.gripper_toggle
