"""A virtual joystick attached through SDL's own API (pygame's bundled SDL 2), for tests.

`SDL_JoystickAttachVirtual` creates a joystick that SDL, and so pygame, treats like a plugged-in
pad; tests set its axes and buttons through ctypes. It is the real input path short of a cable.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
from collections.abc import Iterator

import pytest

SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1


def load_sdl() -> ctypes.CDLL:
    """pygame's bundled libSDL2 with the signatures the tests call (skips if it is not bundled)."""
    import pygame

    paths = glob.glob(os.path.join(os.path.dirname(pygame.__file__), "..", "pygame.libs", "libSDL2-2*"))
    if not paths:
        pytest.skip("this pygame build does not bundle libSDL2, so no virtual joystick can be attached")
    sdl = ctypes.CDLL(paths[0])
    sdl.SDL_JoystickOpen.restype = ctypes.c_void_p
    sdl.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    sdl.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    return sdl


@contextlib.contextmanager
def attached_virtual_pad() -> Iterator[tuple[ctypes.CDLL, int, int]]:
    """(sdl, handle, index) of a 6-axis, 12-button virtual pad, detached again on exit."""
    import pygame

    sdl = load_sdl()
    pygame.display.init()
    pygame.joystick.init()
    index = sdl.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_GAMECONTROLLER, 6, 12, 1)
    assert index >= 0
    handle = sdl.SDL_JoystickOpen(index)
    try:
        yield sdl, handle, index
    finally:
        sdl.SDL_JoystickClose(ctypes.c_void_p(handle))
        sdl.SDL_JoystickDetachVirtual(index)
        pygame.joystick.quit()
