# Exercised by tests/test_faults_arguments.py, tests/test_faults_files.py
"""Exceptions shared by every layer.

`UserInputError` is the one a person sees: its message is a single sentence saying what was wrong
and what to do instead. The CLI prints it and exits with code 2; nothing may be half-written when
it is raised (validate before writing, write through temporary files and atomic renames).
"""


class LilacError(Exception):
    """Base class of every error raised on purpose by lilac-robot."""


class UserInputError(LilacError, ValueError):
    """Bad input from a person (argument, file, utterance, device): one sentence, exit code 2."""


class RobotFault(LilacError, RuntimeError):
    """The robot backend reported a fault (reflex, lost connection); the robot has been stopped."""
