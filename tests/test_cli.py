import argparse
import subprocess
import sys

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
