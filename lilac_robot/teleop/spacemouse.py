"""A 3Dconnexion SpaceMouse through pyspacemouse (optional extra: pip install 'lilac-robot[spacemouse]').

Pushing the cap right/forward gives z_0/z_1 (pyspacemouse's x and y, already in [-1, 1]); the
left button toggles the gripper and the right button opens the correction prompt.
"""

from __future__ import annotations

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.teleop.human import DeviceReading
from lilac_robot.teleop.input import InputDeviceLost

BUTTON_NAMES = ("gripper_toggle", "new_correction")


class SpaceMouse:
    """SpaceMouse `Device` (see the module docstring)."""

    def __init__(self, dead_band: float = 0.05) -> None:
        try:
            import pyspacemouse
        except ImportError:
            raise UserInputError("SpaceMouse input needs pyspacemouse; install it with pip install 'lilac-robot[spacemouse]'") from None
        self._driver = pyspacemouse
        if not pyspacemouse.open():
            raise UserInputError("no SpaceMouse found (or no permission on its hidraw device); plug it in or use --input gamepad")
        self._dead_band = dead_band
        self._previous_buttons = [0, 0]
        self._closed = False

    def read(self) -> DeviceReading:
        state = self._driver.read()
        if state is None:
            raise InputDeviceLost("the SpaceMouse stopped answering")
        z = np.array([state.x, state.y], dtype=float)
        z[np.abs(z) < self._dead_band] = 0.0
        buttons = list(state.buttons)[: len(BUTTON_NAMES)]
        pressed = {name for name, now, before in zip(BUTTON_NAMES, buttons, self._previous_buttons) if now and not before}
        self._previous_buttons = buttons + [0] * (len(BUTTON_NAMES) - len(buttons))
        return DeviceReading(z=np.clip(z, -1.0, 1.0), pressed=frozenset(pressed))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._driver.close()
