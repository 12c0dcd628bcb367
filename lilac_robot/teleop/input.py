# Exercised by tests/test_teleop_gamepad.py, tests/test_teleop_human.py
"""The input-source contract and the scripted device.

An `InputSource` is polled once per control step with what the robot looks like now and the
control space in force, and answers with a `UserInput`. People's devices (gamepad, keyboard,
SpaceMouse, language console) ignore the arguments; a simulated user uses them to choose z, so the
same session loop serves both. A source that can no longer deliver raises `InputDeviceLost` (the
session stops the robot and ends with the message); a finite script raises `InputFinished`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Protocol, runtime_checkable

from lilac_robot.control.base import ControlSpace, UserInput
from lilac_robot.errors import LilacError
from lilac_robot.robot.base import Observation

BUTTONS: tuple[str, ...] = ("gripper_toggle", "new_correction", "end_correction", "cycle_mode", "stop", "takeover")
"""Every logical button a device maps. `new_correction` opens the language prompt; the rest are
`UserInput` fields of the same name."""


class InputDeviceLost(LilacError):
    """The input device went away (unplugged, window closed); the message says which and why."""


class InputFinished(LilacError):
    """A scripted source has no more inputs; the session ends normally."""


@runtime_checkable
class InputSource(Protocol):
    """Anything that produces one `UserInput` per control step."""

    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        """This step's input; may raise `InputDeviceLost` or `InputFinished`."""
        ...

    def close(self) -> None:
        """Release the device; safe to call twice."""
        ...


class ScriptedInput:
    """Replays a fixed sequence of inputs (tests, session replay); then raises `InputFinished`."""

    def __init__(self, inputs: Iterable[UserInput]) -> None:
        self._inputs: Sequence[UserInput] = list(inputs)
        self._index = 0

    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        if self._index >= len(self._inputs):
            raise InputFinished(f"the input script ended after {len(self._inputs)} steps")
        user_input = self._inputs[self._index]
        self._index += 1
        return user_input

    def close(self) -> None:
        """Nothing to release."""
