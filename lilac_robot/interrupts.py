"""Ctrl-C at safe points: long loops stop between units of work, never inside one.

Python raises `KeyboardInterrupt` wherever the main thread happens to be when SIGINT arrives,
including inside a garbage-collection callback, where it is printed and swallowed and the loop
runs on. `deferred_interrupt()` instead records the signal; the loop calls `check()` after each
finished unit (an episode written, an epoch saved) and `KeyboardInterrupt` is raised there.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class InterruptFlag:
    """Set by SIGINT while `deferred_interrupt` is active; `check()` raises once it is set."""

    def __init__(self) -> None:
        self.requested = False

    def check(self) -> None:
        """Raise `KeyboardInterrupt` if Ctrl-C was pressed since the context was entered."""
        if self.requested:
            raise KeyboardInterrupt


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[InterruptFlag]:
    """Defer SIGINT to the loop's `check()` calls (a no-op outside the main thread)."""
    flag = InterruptFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def record(_signum: int, _frame: object) -> None:
        flag.requested = True

    previous = signal.signal(signal.SIGINT, record)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
