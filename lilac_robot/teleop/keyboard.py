# Exercised by tests/test_teleop_human.py
"""The keyboard as a stick-and-buttons device, through a small pygame window that has the focus.

Arrows or WASD drive z (right/left = +/- z_0, up/down = +/- z_1; opposite keys cancel), full
deflection while held. Buttons: space = gripper, c = new correction (then type in the terminal),
e = end correction, m = cycle end-effector mode, t = take over / hand back, Esc or q = stop. Held keys are tracked from
key-down/key-up events. Closing the window raises `InputDeviceLost`.
"""

from __future__ import annotations

import os

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.teleop.human import DeviceReading
from lilac_robot.teleop.input import InputDeviceLost

HELP_TEXT = "arrows/WASD: move   space: gripper   c: correction   e: end correction   m: mode   esc/q: stop"


class Keyboard:
    """Keyboard `Device` (see the module docstring)."""

    def __init__(self) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("SDL_VIDEODRIVER")):
            raise UserInputError("keyboard input needs a display for its window and none is set; run on a desktop or use --input gamepad")
        import pygame

        self._pygame = pygame
        pygame.display.init()
        pygame.font.init()
        self._screen = pygame.display.set_mode((760, 40))
        pygame.display.set_caption("lilac teleop: keyboard (keep this window focused)")
        font = pygame.font.Font(None, 20)
        self._screen.blit(font.render(HELP_TEXT, True, (230, 230, 230)), (8, 12))
        pygame.display.flip()
        k = pygame
        self._axes = {
            k.K_RIGHT: (0, 1.0), k.K_d: (0, 1.0), k.K_LEFT: (0, -1.0), k.K_a: (0, -1.0),
            k.K_UP: (1, 1.0), k.K_w: (1, 1.0), k.K_DOWN: (1, -1.0), k.K_s: (1, -1.0),
        }  # fmt: skip
        self._buttons = {
            k.K_SPACE: "gripper_toggle", k.K_c: "new_correction", k.K_e: "end_correction",
            k.K_m: "cycle_mode", k.K_t: "takeover", k.K_ESCAPE: "stop", k.K_q: "stop",
        }  # fmt: skip
        self._held: set[int] = set()
        self._closed = False

    def read(self) -> DeviceReading:
        pygame = self._pygame
        pressed: set[str] = set()
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                raise InputDeviceLost("the keyboard window was closed")
            if event.type == pygame.KEYDOWN:
                self._held.add(event.key)
                if event.key in self._buttons:
                    pressed.add(self._buttons[event.key])
            elif event.type == pygame.KEYUP:
                self._held.discard(event.key)
            elif event.type == pygame.WINDOWFOCUSLOST:
                self._held.clear()  # keys released elsewhere never send KEYUP here
        z = np.zeros(2)
        for key in self._held:
            if key in self._axes:
                axis, sign = self._axes[key]
                z[axis] += sign
        return DeviceReading(z=np.clip(z, -1.0, 1.0), pressed=frozenset(pressed))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._pygame.display.quit()
