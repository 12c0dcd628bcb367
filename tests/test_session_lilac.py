"""LILAC and imitation sessions with real (tiny) trained runs, the real sentence encoder and the
simulated arm: the correction lifecycle as a person would drive it, its log, and exact replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lilac_robot.control.base import UserInput
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.teleop.factory import build_controller, build_sim_robot
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.live import LiveSession, SessionOptions
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.teleop.log import SessionLogWriter, read_session_log
from lilac_robot.teleop.replay import replay_session
from lilac_robot.teleop.session import run_session

SEED = 1
INSTRUCTION = "put the banana in the basket"


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """A LILAC and an imitation run trained for a few epochs on synthetic episodes (seconds)."""
    episodes = synthetic_episodes(0, per_task=2, per_correction=2, steps=20)
    root = tmp_path_factory.mktemp("runs")
    for kind in ("lilac", "imitation"):
        train(episodes, TrainConfig(model=kind, epochs=3, hidden_dim=32), root / kind, progress=False)
    return {"lilac": root / "lilac", "imitation": root / "imitation", "root": root}


def _header(controller: str, run: Path) -> dict:
    options = SessionOptions(
        controller=controller, run=run, robot="sim", host=None, input_device="scripted", gamepad_config=None,
        task=None, seed=SEED, control_rate_hz=10.0, linear_speed_mps=0.1, angular_speed_radps=0.5, log_path=None,
    )  # fmt: skip
    return LiveSession(options).header(SafetyLimits())


def test_lilac_correction_lifecycle_is_logged_and_replays_exactly(runs, tmp_path):
    controller = build_controller("lilac", runs["root"])  # RUN/<controller> is found too
    robot, _ = build_sim_robot(None, SEED, 10.0)
    controller.reset(robot.observe())
    push = np.array([0.8, 0.3])
    script = (
        [UserInput(z=push)] * 2  # no instruction yet: zero motion
        + [UserInput(utterance=INSTRUCTION)]
        + [UserInput(z=push)] * 4
        + [UserInput(utterance="what is the capital of france")]  # rejected
        + [UserInput(z=push, utterance="go left a bit")]
        + [UserInput(z=push)] * 4
        + [UserInput(end_correction=True)]
        + [UserInput(z=push)] * 3
    )
    log_path = tmp_path / "lilac.jsonl"
    log = SessionLogWriter(log_path, _header("lilac", runs["root"] / "lilac"))
    result = run_session(robot, controller, ScriptedInput(script), log=log)
    log.close()
    robot.close()
    assert result.outcome == "finished"
    steps = read_session_log(log_path).steps
    assert steps[0]["command"]["twist_base"] == [0.0] * 6 and steps[0]["control_space"] is None
    assert steps[2]["parse"]["intent"] == "pick-banana" and steps[2]["parse"]["alpha"] == 1.0
    assert steps[3]["status"]["instruction"] == INSTRUCTION and steps[3]["control_space"] is not None
    assert any(np.abs(steps[3]["command"]["twist_base"]) > 0)
    rejected = steps[7]
    assert rejected["parse"]["accepted"] is False
    assert steps[8]["control_space"]["label"] == f"instruction: {INSTRUCTION}"  # the space stayed the instruction's
    assert "not understood" in steps[7]["status"]["message"] and rejected["parse"]["closest"]
    correction = steps[8]
    assert correction["parse"]["intent"] == "left" and correction["parse"]["alpha"] == 0.0
    assert correction["status"]["correction"] == "go left a bit"
    # The correction's space takes effect at the next step; with alpha = 0 it ignores the state.
    assert steps[9]["control_space"]["label"] == "correction: go left a bit"
    assert steps[9]["control_space"]["basis_twist_base"] == steps[12]["control_space"]["basis_twist_base"]
    assert steps[13]["status"]["correction"] is None  # ended: back to the instruction
    assert steps[14]["control_space"]["label"] == f"instruction: {INSTRUCTION}"

    report = replay_session(read_session_log(log_path))
    assert report.identical and report.commands_compared == len(script), report


def test_imitation_acts_after_the_instruction(runs):
    controller = build_controller("imitation", runs["imitation"])
    robot, _ = build_sim_robot(None, SEED, 10.0)
    controller.reset(robot.observe())
    commands = []
    run_session(
        robot,
        controller,
        ScriptedInput([UserInput(), UserInput(utterance=INSTRUCTION)] + [UserInput()] * 3),
        on_step=lambda i: commands.append(i.command),
    )
    robot.close()
    assert not commands[1].twist_base.any()  # the instruction applies from the next step
    assert any(c.twist_base.any() for c in commands[2:])
    assert controller.status().instruction == INSTRUCTION


def test_a_run_without_the_chosen_model_is_a_one_sentence_error(runs):
    from lilac_robot.errors import UserInputError

    with pytest.raises(UserInputError, match="holds a lilac model"):
        build_controller("lila", runs["lilac"])
    with pytest.raises(UserInputError, match="has no nolang model"):
        build_controller("nolang", runs["root"])
    with pytest.raises(UserInputError, match="needs a trained model"):
        build_controller("lilac", None)
