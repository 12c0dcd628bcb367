# Exercised by tests/test_faults_arguments.py, tests/test_generate.py
"""What this machine allows: usable CPUs, how many worker processes to start, free disk and memory.

Long jobs check these before they start, so a count the machine cannot hold is refused in one
sentence instead of failing hours later (or swapping the machine to a halt).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from lilac_robot.errors import UserInputError


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def cap_workers(requested: int | None, jobs: int) -> int:
    """min(requested (None: every usable CPU), jobs, usable CPUs), at least 1.

    Each worker holds its own simulation and models, so more workers than jobs or CPUs only cost
    memory; when the request is cut, one note says so on stderr.
    """
    cpus = usable_cpus()
    wanted = cpus if requested is None else requested
    workers = max(1, min(wanted, jobs, cpus))
    if requested is not None and workers < requested:
        print(f"lilac: note: starting {workers} worker(s), not {requested}, for {jobs} job(s) on {cpus} usable CPU(s)", file=sys.stderr)
    return workers


def available_memory_bytes() -> int:
    """Memory available to new allocations without swapping (Linux MemAvailable), else physical free pages."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def require_memory(needed_bytes: float, what: str, remedy: str) -> None:
    """`UserInputError` if `needed_bytes` exceed the available memory."""
    available = available_memory_bytes()
    if needed_bytes > available:
        raise UserInputError(
            f"{what} needs about {needed_bytes / 1e9:.1f} GB of memory, but only {available / 1e9:.1f} GB is available; {remedy}"
        )


def require_disk(folder: Path, needed_bytes: float, what: str, remedy: str) -> None:
    """`UserInputError` if `needed_bytes` exceed the free space of the file system holding `folder`."""
    existing = Path(os.path.abspath(folder))
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    if needed_bytes > free:
        raise UserInputError(
            f"{what} needs at least {needed_bytes / 1e9:.1f} GB of disk, but {existing} has only {free / 1e9:.1f} GB free; {remedy}"
        )
