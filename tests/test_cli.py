import argparse
import os
import subprocess
import sys
from pathlib import Path

from lilac_robot.cli import build_parser


def test_help_lists_commands_and_exits_zero():
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "bench" in result.stdout


def test_unknown_command_exits_two():
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", "fly"], capture_output=True, text=True)
    assert result.returncode == 2


def _subparsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """Every parser below `parser`, depth first."""
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):  # aliases map to the same parser
                found += [child, *_subparsers(child)]
    return found


def test_every_commands_help_formats():
    """`lilac train --help` once crashed (a '%' in a help text that argparse formats); every command's help must print."""
    commands = _subparsers(build_parser())
    assert len(commands) > 20
    for command in commands:
        assert command.format_help().startswith("usage: lilac "), command.prog


def test_an_evaluation_on_worker_processes_ends_without_resource_tracker_warnings(synthetic_run: Path, tmp_path: Path):
    """scikit-learn (imported by sentence-transformers) made every worker register a joblib/loky
    semaphore that the resource tracker reported as leaked at exit; `lilac` switches joblib's
    multiprocessing off, which it never uses."""
    env = {key: value for key, value in os.environ.items() if key != "JOBLIB_MULTIPROCESSING"}
    args = ["eval", "--runs", str(synthetic_run), "--methods", "lilac", "--tasks", "pick-banana", "--episodes", "2"]
    args += ["--users", "population", "--workers", "2", "--out", str(tmp_path / "results")]
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "resource_tracker" not in result.stderr, result.stderr[-2000:]
