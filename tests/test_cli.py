import subprocess
import sys


def test_help_lists_commands_and_exits_zero():
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "bench" in result.stdout


def test_unknown_command_exits_two():
    result = subprocess.run([sys.executable, "-m", "lilac_robot.cli", "fly"], capture_output=True, text=True)
    assert result.returncode == 2
