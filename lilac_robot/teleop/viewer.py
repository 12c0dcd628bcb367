# Exercised by tests/test_session.py, tests/test_session_lilac.py
"""The MuJoCo passive viewer during a session: arrows of the control space and the status text.

`SessionViewer.update(...)` is called once per control step from the session loop's `on_step`:
it redraws the two control-space arrows in the viewer's user scene, sets the text overlay, and
syncs the viewer with the physics state. Closing the viewer window raises `InputDeviceLost`, so
the session stops the robot and ends with that reason.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from lilac_robot.control.base import ControllerStatus, ControlSpace
from lilac_robot.teleop.display import add_control_space_arrows, status_lines
from lilac_robot.teleop.input import InputDeviceLost


def display_available() -> bool:
    """True when an X11 or Wayland display is set (the passive viewer needs a window)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class SessionViewer:
    """A passive viewer on the simulated scene (needs a display; see `display_available`)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        import mujoco.viewer

        self._handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)

    def update(self, tcp_position_base: np.ndarray, space: ControlSpace | None, status: ControllerStatus) -> None:
        """Redraw arrows and text and sync; raises `InputDeviceLost` once the window is closed."""
        if not self._handle.is_running():
            raise InputDeviceLost("the viewer window was closed")
        with self._handle.lock():
            self._handle.user_scn.ngeom = 0
            add_control_space_arrows(self._handle.user_scn, space, tcp_position_base)
            rows = status_lines(status, space)
            self._handle.set_texts(
                (
                    mujoco.mjtFontScale.mjFONTSCALE_150,
                    mujoco.mjtGridPos.mjGRID_TOPLEFT,
                    "\n".join(r[0] for r in rows),
                    "\n".join(r[1] for r in rows),
                )
            )
        self._handle.sync()

    def close(self) -> None:
        self._handle.close()
