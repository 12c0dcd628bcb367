# Exercised by tests/test_teleop_human.py, tests/test_session_stop.py
"""The terminal language console: a reader thread and a queue, so typing never stalls the loop.

A daemon thread reads lines from a stream (the bytes of stdin by default; bytes that are not
UTF-8 become U+FFFD, which parsing removes, so a stray byte never ends the console) and queues
them; the control loop takes at most one finished line per step without waiting. `open_prompt()`
prints a prompt and marks the console as prompting until the next line arrives (an empty line
cancels), which makes `HumanInput` command zero velocity while the person types. A line typed without opening the
prompt (the first instruction, say) is taken as well. At end of input the thread stops quietly.
"""

from __future__ import annotations

import queue
import sys
import threading
from typing import BinaryIO, TextIO


class TerminalConsole:
    """Non-blocking line input from a stream (see the module docstring)."""

    def __init__(self, stream: TextIO | BinaryIO | None = None, out: TextIO | None = None, prompt: str = "say> ") -> None:
        self._stream = stream if stream is not None else getattr(sys.stdin, "buffer", sys.stdin)
        self._out = out if out is not None else sys.stderr
        self._prompt = prompt
        self._lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._prompting = threading.Event()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._read_lines, name="lilac-console", daemon=True)
        self._thread.start()

    def _read_lines(self) -> None:
        while not self._closed.is_set():
            try:
                line = self._stream.readline()
            except (OSError, ValueError):  # stdin closed or not readable (no terminal): no language input
                return
            if isinstance(line, bytes):
                line = line.decode("utf-8", errors="replace")
            if line == "":  # end of input
                return
            self._lines.put(line.strip())

    @property
    def prompting(self) -> bool:
        return self._prompting.is_set()

    def open_prompt(self) -> None:
        if not self._prompting.is_set():
            self._prompting.set()
            self._out.write(f"\n{self._prompt}")
            self._out.flush()

    def take_utterance(self) -> str | None:
        try:
            line = self._lines.get_nowait()
        except queue.Empty:
            return None
        self._prompting.clear()
        return line or None

    def close(self) -> None:
        """Stop taking lines (the reader thread is a daemon: a pending read never blocks exit)."""
        self._closed.set()
