"""`lilac record` end to end in simulation with SDL's virtual joystick as the pad: the demonstration
is saved in the dataset format with the utterance, and with the task's verdict and the session's
ending in its metadata."""

from __future__ import annotations

import numpy as np
from sdl_pad import attached_virtual_pad

UTTERANCE = "put the banana in the basket"


def test_record_saves_the_demonstration_with_its_utterance_and_task_verdict(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.chdir(tmp_path)

    from lilac_robot.cli import main
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.teleop.log import read_session_log

    with attached_virtual_pad() as (sdl, handle, _):
        sdl.SDL_JoystickSetVirtualAxis(handle, 0, 32767)  # stick fully right: base -y
        sdl.SDL_JoystickUpdate()
        code = main(
            [
                "record",
                "--task",
                "pick-banana",
                "--out",
                "data",
                "--utterance",
                UTTERANCE,
                "--max-seconds",
                "0.6",
                "--headless",
                "--seed",
                "1",
            ]
        )
    assert code == 0
    (episode,) = read_episodes(tmp_path / "data")
    assert episode.source == "teleop" and episode.intent == "pick-banana" and episode.seed == 1
    assert [u.text for u in episode.utterances] == [UTTERANCE]
    assert episode.metadata["success"] is False and episode.metadata["failure_cause"] is None
    assert episode.metadata["end_reason"] == "the 0.6 s time limit was reached"
    assert episode.num_steps == 7  # 6 commands and the final observation
    assert episode.ee_position[-1, 1] - episode.ee_position[0, 1] < -0.03  # it moved right (base -y)
    session = read_session_log(tmp_path / episode.metadata["session_log"])
    assert session.end["task"]["success"] is False and len(session.steps) == 6
    np.testing.assert_allclose(session.steps[0]["input"]["z"], [1.0, 0.0], atol=1e-3)  # SDL axes run to 32767 of 32768
