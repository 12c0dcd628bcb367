# Exercised by tests/test_console_parts.py
"""The browser page as an input device and a language console, and the session's input source.

Everything the page sends arrives on viser's callback threads; the session loop polls once per
control step. `PageDevice` and `PageConsole` are the meeting point, each behind a lock:

* the stick: the latest z in [-1, 1]^2 the page reported (its pad, a gamepad through the
  Gamepad API, or the keyboard), with the wall time it arrived. The page repeats a held stick
  every `client.js` heartbeat (0.2 s); a z older than `STICK_TIMEOUT_S` reads as zero, so a page
  that froze, lost its connection or was closed never keeps the arm moving;
* buttons pressed since the last poll (gripper, new correction, end correction, mode, stop);
* utterances typed and submitted, in order; "new correction" opens the prompt, and while it is
  open the stick reads zero (as `teleop.human.HumanInput` does for the terminal console).

`ConsoleInput` is `HumanInput` over these two, plus the index changes taught on the page: a change
queued by `queue_index_change` is put in force at the start of the next poll, before that step's
input is returned, and written to the session log as `{"type": "index", "step": t, ...}` so that
`lilac replay` applies it before the same step.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Final

import numpy as np

from lilac_robot.control.base import ControlSpace, UserInput
from lilac_robot.robot.base import Observation
from lilac_robot.teleop.human import DeviceReading, HumanInput
from lilac_robot.teleop.input import BUTTONS, InputFinished
from lilac_robot.teleop.log import SessionLogWriter

STICK_TIMEOUT_S: Final[float] = 0.5


class PageDevice:
    """The page's stick and buttons as a `teleop.human.Device` (see the module docstring)."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._z = np.zeros(2)
        self._z_time = -np.inf
        self._pressed: set[str] = set()

    def set_stick(self, x: float, y: float) -> None:
        """The stick as the page reports it (clipped to [-1, 1]; not-a-number reads as zero)."""
        z = np.nan_to_num(np.array([x, y], dtype=float), nan=0.0, posinf=1.0, neginf=-1.0)
        with self._lock:
            self._z = np.clip(z, -1.0, 1.0)
            self._z_time = self._clock()

    def press(self, button: str) -> None:
        """A logical button (`teleop.input.BUTTONS`) pressed on the page."""
        if button not in BUTTONS:
            raise ValueError(f"unknown button {button!r}; one of {', '.join(BUTTONS)}")
        with self._lock:
            self._pressed.add(button)

    def release_stick(self) -> None:
        """Back to centre at once (the page disconnected)."""
        with self._lock:
            self._z = np.zeros(2)

    @property
    def stick(self) -> np.ndarray:
        """The stick as it reads now: the latest z, or zero once it is older than `STICK_TIMEOUT_S`."""
        with self._lock:
            return self._z.copy() if self._clock() - self._z_time <= STICK_TIMEOUT_S else np.zeros(2)

    def read(self) -> DeviceReading:
        z = self.stick
        with self._lock:
            pressed, self._pressed = frozenset(self._pressed), set()
        return DeviceReading(z=z, pressed=pressed)

    def clear(self) -> None:
        """Forget pressed buttons and the stick (a new episode starts from rest)."""
        with self._lock:
            self._pressed.clear()
            self._z = np.zeros(2)

    def close(self) -> None:
        """Nothing to release: the page stays open for the next episode."""


class PageConsole:
    """Utterances submitted on the page, as a `teleop.human.Console`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._lines: deque[str] = deque()
        self._prompting = False

    def submit(self, text: str) -> None:
        """An utterance the person submitted (typed or spoken into the page)."""
        with self._lock:
            self._lines.append(text)

    @property
    def prompting(self) -> bool:
        with self._lock:
            return self._prompting

    def open_prompt(self) -> None:
        with self._lock:
            self._prompting = True

    def cancel_prompt(self) -> None:
        """The person closed the prompt without saying anything."""
        with self._lock:
            self._prompting = False

    def take_utterance(self) -> str | None:
        with self._lock:
            if not self._lines:
                return None
            self._prompting = False
            line = self._lines.popleft().strip()
        return line or None

    def clear(self) -> None:
        """Drop utterances not yet taken (a new episode starts with none)."""
        with self._lock:
            self._lines.clear()
            self._prompting = False

    def close(self) -> None:
        """Nothing to release: the page stays open for the next episode."""


class ConsoleInput(HumanInput):
    """The page as the session's `InputSource` (module docstring). `apply_index(change)` puts an
    index change in force (the controller's runtime `use_index`); `finish(reason)` ends the
    session at the next poll (the proctor's stop)."""

    def __init__(
        self, device: PageDevice, console: PageConsole, apply_index: Callable[[Any], None], log: SessionLogWriter | None = None
    ) -> None:
        super().__init__(device, console)
        self._apply_index = apply_index
        self._log = log
        self._lock = threading.Lock()
        self._changes: list[Any] = []
        self._finish_reason: str | None = None
        self.steps_polled = 0

    def queue_index_change(self, change: Any) -> None:
        """Put `change` (a `models.runtime.IndexChange`) in force before the next step."""
        with self._lock:
            self._changes.append(change)

    def finish(self, reason: str) -> None:
        """End the session at the next poll with outcome "finished" and this reason."""
        with self._lock:
            self._finish_reason = reason

    def apply_pending(self) -> list[Any]:
        """Put every queued change in force now (without logging: the session is over); returns them."""
        with self._lock:
            changes, self._changes = self._changes, []
        for change in changes:
            self._apply_index(change)
        return changes

    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        with self._lock:
            changes, self._changes = self._changes, []
            finish = self._finish_reason
        for change in changes:
            self._apply_index(change)
            if self._log is not None:
                self._log.write({"type": "index", "step": self.steps_polled, **change.to_json()})
        if finish is not None:
            raise InputFinished(finish)
        user_input = super().poll(observation, control_space)
        self.steps_polled += 1
        return user_input
