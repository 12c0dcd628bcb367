"""`lilac teleop`, `lilac record` and `lilac replay` on bad input: one sentence, exit 2, nothing written.
Also `lilac teleop` end to end in simulation with SDL's virtual joystick as the pad."""

import os
import subprocess
import sys

import pytest
from sdl_pad import attached_virtual_pad

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}


def _lilac(*args, cwd):
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, env=ENV, cwd=cwd, timeout=120)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["teleop", "--controller", "telepathy"], "unknown controller 'telepathy'"),
        (["teleop", "--controller", "lilac"], "needs a trained model; pass --run"),
        (["teleop", "--controller", "endeff", "--robot", "franka"], "needs --host"),
        (["teleop", "--controller", "endeff", "--input", "mind"], "unknown input device"),
        (["teleop", "--controller", "endeff", "--rate", "500"], "--rate must be in"),
        (["teleop", "--controller", "endeff", "--task", "juggle"], "unknown task id"),
        (["teleop", "--controller", "endeff", "--headless"], "no gamepad found"),
        (["teleop", "--controller", "endeff", "--speech-model", "whisper-small"], "--speech-model whisper-small is not a folder"),
        (["record", "--task", "pick-banana", "--out", "data", "--episodes", "0"], "--episodes must be at least 1"),
        (["replay", "missing.jsonl"], "no session log at"),
    ],
)
def test_bad_input_is_one_sentence_and_exit_two(tmp_path, args, message):
    result = _lilac(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # nothing written, nothing moved


def test_teleop_end_to_end_with_a_virtual_pad_writes_log_and_video_and_replays(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.chdir(tmp_path)

    from lilac_robot.cli import main
    from lilac_robot.teleop.log import read_session_log

    with attached_virtual_pad() as (sdl, handle, _):
        sdl.SDL_JoystickSetVirtualAxis(handle, 1, -32768)  # stick fully up: forward
        sdl.SDL_JoystickUpdate()
        code = main(
            [
                "teleop",
                "--controller",
                "endeff",
                "--headless",
                "--seed",
                "2",
                "--max-seconds",
                "1.0",
                "--log",
                "s.jsonl",
                "--video",
                "s.mp4",
            ]
        )
    assert code == 0
    session = read_session_log(tmp_path / "s.jsonl")
    assert session.end["outcome"] == "done" and "time limit" in session.end["reason"]
    assert session.end["task"] == {"task_id": "pick-banana", "success": False, "failure_cause": None}  # the default task, unfinished
    assert len(session.steps) == 10 and session.steps[0]["input"]["z"] == [0.0, 1.0]
    moved_x = session.steps[-1]["observation"]["ee_position_base"][0] - session.steps[0]["observation"]["ee_position_base"][0]
    assert 0.06 < moved_x < 0.11  # 0.9 s between the first and last logged observation at 0.1 m/s
    import imageio.v2 as imageio

    frames = imageio.mimread(tmp_path / "s.mp4")
    assert len(frames) == 10 and frames[0].shape == (480, 640, 3)
    assert frames[0][:20].mean() < frames[0][200:260].mean()  # the dark overlay band is drawn at the top
    assert main(["replay", "s.jsonl"]) == 0
