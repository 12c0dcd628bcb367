"""`TrainConfig` is the one declaration of the training settings: `lilac train`'s flags are its
fields, its checks read the same choices, and it imports without numpy or torch (real processes)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lilac_robot.choices import GATE_NAMES
from lilac_robot.cli import build_parser
from lilac_robot.errors import UserInputError
from lilac_robot.models.train_config import TrainConfig

REPO = Path(__file__).resolve().parents[1]


def test_the_settings_and_their_choices_import_with_the_standard_library_alone() -> None:
    # -S: no site-packages, so numpy and torch cannot be imported at all; the child checks that first.
    code = (
        "import importlib.util; assert importlib.util.find_spec('numpy') is None; "
        "import lilac_robot.models.train_config, lilac_robot.choices; print(lilac_robot.models.train_config.TrainConfig().model)"
    )
    child = subprocess.run(
        [sys.executable, "-S", "-c", code],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert child.returncode == 0, child.stderr
    assert child.stdout.strip() == "lilac"


def test_the_command_line_is_built_without_torch() -> None:
    code = "import sys; from lilac_robot.cli import build_parser; build_parser(); print(sorted({'torch', 'mujoco'} & set(sys.modules)))"
    child = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert child.returncode == 0, child.stderr
    assert child.stdout.strip() == "[]"


def test_train_has_one_flag_per_setting_with_its_default() -> None:
    args = build_parser().parse_args(["train", "--model", "lila", "--data", "d", "--out", "o"])
    parsed = {setting.name: getattr(args, setting.name) for setting in dataclasses.fields(TrainConfig)}
    assert TrainConfig(**parsed) == TrainConfig(model="lila")
    args = build_parser().parse_args(
        [
            "train",
            "--model",
            "imitation",
            "--data",
            "d",
            "--out",
            "o",
            "--state-features",
            "absolute",
            "--learning-rate",
            "0.01",
            "--hidden-dim",
            "16",
        ]
    )
    assert (args.state_features, args.learning_rate, args.hidden_dim) == ("absolute", 0.01, 16)


@pytest.mark.parametrize("flags", [["--gate", "oracle"], ["--schedule", "linear"], ["--hidden-dim", "wide"]])
def test_train_refuses_a_value_the_setting_does_not_take(flags: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(["train", "--model", "lilac", "--data", "d", "--out", "o", *flags])
    assert exit_info.value.code == 2
    assert flags[0] in capsys.readouterr().err


def test_validate_checks_the_choices_the_flags_offer() -> None:
    with pytest.raises(UserInputError, match=f"unknown gate 'oracle'; choose one of: {', '.join(GATE_NAMES)}"):
        TrainConfig(gate="oracle").validate()
    with pytest.raises(UserInputError, match="unknown utterance pairing 'task'"):
        TrainConfig(utterance_pairing="task").validate()
    TrainConfig().validate()
