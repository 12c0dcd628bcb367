# Exercised by tests/test_faults_arguments.py
"""Argument validation shared by the command modules: each failure is one sentence, exit code 2."""

from __future__ import annotations

import argparse
from pathlib import Path

from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, TASK_IDS

MAX_SEED = 2**32 - 1


def path_argument(value: str) -> Path:
    """argparse type of every file and folder option: an empty string (it would mean '.') and a NUL
    character (no file system allows one) are refused."""
    if not value.strip():
        raise argparse.ArgumentTypeError("the path is empty; give a file or folder name")
    if "\0" in value:
        raise argparse.ArgumentTypeError("the path holds a NUL character; give a file or folder name without it")
    return Path(value)


def parse_tasks(value: str) -> tuple[str, ...]:
    """'all' or a comma-separated list of task ids -> tuple of task ids (validated)."""
    if value.strip() == "all":
        return TASK_IDS
    tasks = tuple(t.strip() for t in value.split(",") if t.strip())
    unknown = [t for t in tasks if t not in TASK_IDS]
    if unknown or not tasks:
        raise UserInputError(f"unknown task id {unknown[0] if unknown else value!r}; choose 'all' or any of: {', '.join(TASK_IDS)}")
    return tasks


def require_task(value: str) -> str:
    """A single valid task id."""
    if value not in TASK_IDS:
        raise UserInputError(f"unknown task id {value!r}; choose one of: {', '.join(TASK_IDS)}")
    return value


def require_intent(value: str) -> str:
    """A single valid intent id (task or correction)."""
    if value not in INTENT_IDS:
        raise UserInputError(f"unknown intent id {value!r}; choose one of: {', '.join(INTENT_IDS)}")
    return value


def require_seed(value: int) -> int:
    """An integer seed from 0 to `MAX_SEED`."""
    if not 0 <= value <= MAX_SEED:
        raise UserInputError(f"seed must be a whole number from 0 to {MAX_SEED}, got {value}")
    return value


def require_positive(name: str, value: float) -> float:
    """A strictly positive number for the option `name`."""
    if not value > 0:
        raise UserInputError(f"--{name} must be positive, got {value}")
    return value
