# Exercised by tests/test_session_stop.py
"""What a spoken stop does in every controller: zero motion at once, then nothing moves until the
person shows they mean to go on.

A controller engages its `StopHold` when an utterance says stop (`intents.STOP_INTENT`: the parse
of a language controller, `language.reading.says_stop` for one without language), and drops any
correction in force. From that step on every command has exactly zero twist. The hold is released

* by the stick back at centre (|z_0| and |z_1| at most `CENTRE_TOLERANCE`) at a later step, for
  controllers steered by the stick (`release_on_centre=True`): a stick still deflected when the
  person said stop does not carry on;
* by a new accepted utterance (`release()`), for controllers with language: a rejected one
  releases nothing.

The step at which the hold is released still commands zero; motion resumes from the next step,
when a new utterance's control space is in force too. The gripper button keeps working (a person
who stopped may want to let go of an object); the stop button, unlike a spoken stop, ends the
session.
"""

from __future__ import annotations

from typing import Final

import numpy as np

CENTRE_TOLERANCE: Final[float] = 0.05


class StopHold:
    """Zero motion after a spoken stop until released (see the module docstring)."""

    def __init__(self, release_on_centre: bool) -> None:
        self.release_on_centre = release_on_centre
        self.engaged = False
        self._stopped_this_step = False
        self._release_pending = False

    def reset(self) -> None:
        """Not stopped (a new episode)."""
        self.engaged = self._stopped_this_step = self._release_pending = False

    def engage(self) -> None:
        """A stop was said this step: this step and the following ones command zero motion."""
        self.engaged = self._stopped_this_step = True
        self._release_pending = False

    def release(self) -> None:
        """A new utterance was accepted this step: motion resumes from the next step."""
        if self.engaged:
            self._release_pending = True

    def holds(self, z: np.ndarray) -> bool:
        """Whether this step's twist must be zero; call once per step, after the step's utterance."""
        if not self.engaged:
            return False
        if self._stopped_this_step:
            self._stopped_this_step = False
            return True
        centred = self.release_on_centre and float(np.max(np.abs(np.asarray(z, dtype=float)))) <= CENTRE_TOLERANCE
        if self._release_pending or centred:
            self.engaged = self._release_pending = False
        return True
