"""Gamepad input through real SDL: a virtual joystick attached via SDL's own API stands in for a pad.

pygame bundles SDL 2, whose `SDL_JoystickAttachVirtual` creates a joystick that SDL (and so
pygame) treats like a plugged-in device; this test drives its axes and buttons through ctypes. It
is the real input path end to end, short of a USB cable.
"""

import ctypes
import json
import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
import pygame  # noqa: E402 -- a dependency: its absence must fail, not skip

from lilac_robot.errors import UserInputError  # noqa: E402
from lilac_robot.teleop.gamepad import PRESETS, Gamepad, GamepadMapping, load_mapping  # noqa: E402
from lilac_robot.teleop.input import InputDeviceLost  # noqa: E402
from sdl_pad import attached_virtual_pad  # noqa: E402


@pytest.fixture
def virtual_pad():
    with attached_virtual_pad() as pad:
        yield pad


def test_stick_and_button_edges_through_sdl(virtual_pad, tmp_path):
    sdl, handle, _ = virtual_pad
    config = tmp_path / "pad.json"
    config.write_text(json.dumps({"preset": "xbox", "dead_band": 0.2, "buttons": {"stop": 6}}))
    pad = Gamepad(config)
    assert pad.mapping.buttons["stop"] == 6 and pad.mapping.buttons["gripper_toggle"] == 0
    sdl.SDL_JoystickSetVirtualAxis(handle, 0, 16384)  # right, half deflection
    sdl.SDL_JoystickSetVirtualAxis(handle, 1, -32768)  # SDL y points down: full up
    sdl.SDL_JoystickSetVirtualButton(handle, 0, 1)
    sdl.SDL_JoystickUpdate()
    reading = pad.read()
    np.testing.assert_allclose(reading.z, [(16384 / 32767 - 0.2) / 0.8, 1.0], atol=1e-3)
    assert reading.pressed == {"gripper_toggle"}
    # Held, not pressed again: no new edge. Released and tapped between two reads: counted.
    assert pad.read().pressed == frozenset()
    for state in (0, 1, 0):
        sdl.SDL_JoystickSetVirtualButton(handle, 6, state)
        sdl.SDL_JoystickUpdate()
    sdl.SDL_JoystickSetVirtualAxis(handle, 0, 3000)  # inside the dead-band
    sdl.SDL_JoystickUpdate()
    reading = pad.read()
    assert reading.pressed == {"stop"} and reading.z[0] == 0.0
    pad.close()


def test_unplugging_the_pad_is_a_lost_device(virtual_pad):
    sdl, handle, index = virtual_pad
    pad = Gamepad()
    sdl.SDL_JoystickClose(ctypes.c_void_p(handle))
    sdl.SDL_JoystickDetachVirtual(index)
    with pytest.raises(InputDeviceLost, match="disconnected"):
        for _ in range(3):
            pad.read()


def test_no_pad_and_bad_mapping_files_are_one_sentence_errors(tmp_path):
    pygame.display.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        with pytest.raises(UserInputError, match="no gamepad found"):
            Gamepad()
    bad = tmp_path / "bad.json"
    bad.write_text('{"buttons": {"jump": 1}}')
    with pytest.raises(UserInputError, match="jump"):
        load_mapping(bad)
    bad.write_text("{")
    with pytest.raises(UserInputError, match="not valid JSON"):
        load_mapping(bad)
    with pytest.raises(UserInputError, match="dead_band"):
        GamepadMapping(dead_band=1.0)


def test_dead_band_shaping_is_continuous_and_reaches_full_scale():
    mapping = PRESETS["xbox"]
    d = mapping.dead_band
    assert mapping.shape_axis(d, False) == 0.0
    assert mapping.shape_axis(d + 1e-9, False) == pytest.approx(0.0, abs=1e-8)
    assert mapping.shape_axis(1.0, False) == 1.0 and mapping.shape_axis(-1.0, True) == 1.0
    assert load_mapping(None, "Logitech Dual Action").buttons == PRESETS["f310-directinput"].buttons
