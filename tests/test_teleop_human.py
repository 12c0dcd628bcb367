"""A person's input: keyboard events through pygame (SDL dummy video driver), the non-blocking
language console, and their combination (z held at zero while a correction is being typed)."""

import io
import os
import threading
import time

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
import pygame  # noqa: E402 -- a dependency: its absence must fail, not skip

from lilac_robot.teleop.console import TerminalConsole  # noqa: E402
from lilac_robot.teleop.human import DeviceReading, HumanInput  # noqa: E402
from lilac_robot.teleop.input import InputDeviceLost  # noqa: E402
from lilac_robot.teleop.keyboard import Keyboard  # noqa: E402


def _post(kind, key):
    pygame.event.post(pygame.event.Event(kind, key=key, mod=0, unicode="", scancode=0))


def test_keyboard_holds_keys_maps_buttons_and_reports_a_closed_window():
    keyboard = Keyboard()
    try:
        _post(pygame.KEYDOWN, pygame.K_UP)
        _post(pygame.KEYDOWN, pygame.K_d)
        _post(pygame.KEYDOWN, pygame.K_SPACE)
        reading = keyboard.read()
        np.testing.assert_array_equal(reading.z, [1.0, 1.0])
        assert reading.pressed == {"gripper_toggle"}
        assert keyboard.read().pressed == frozenset()  # space still held: no new press
        _post(pygame.KEYUP, pygame.K_d)
        _post(pygame.KEYDOWN, pygame.K_DOWN)  # up + down cancel
        _post(pygame.KEYDOWN, pygame.K_m)
        reading = keyboard.read()
        np.testing.assert_array_equal(reading.z, [0.0, 0.0])
        assert reading.pressed == {"cycle_mode"}
        pygame.event.post(pygame.event.Event(pygame.QUIT))
        with pytest.raises(InputDeviceLost, match="closed"):
            keyboard.read()
    finally:
        keyboard.close()


class _PipeStream:
    """A blocking line stream fed by the test, like a terminal the person types into."""

    def __init__(self):
        read_fd, write_fd = os.pipe()
        self.reader = os.fdopen(read_fd, "r")
        self.writer = os.fdopen(write_fd, "w")

    def type_line(self, text):
        self.writer.write(text + "\n")
        self.writer.flush()


class _Stick:
    def __init__(self):
        self.reading = DeviceReading()

    def read(self):
        reading, self.reading = self.reading, DeviceReading(z=self.reading.z)
        return reading

    def close(self):
        pass


def _wait_for(predicate, timeout_s=2.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (value := predicate()) is not None:
            return value
        time.sleep(0.005)
    raise AssertionError("timed out")


def test_console_never_blocks_and_zeroes_z_while_typing():
    stream = _PipeStream()
    out = io.StringIO()
    console = TerminalConsole(stream.reader, out)
    stick = _Stick()
    source = HumanInput(stick, console)
    stick.reading = DeviceReading(z=np.array([0.5, -0.5]))
    started = time.perf_counter()
    first = source.poll(None, None)
    assert time.perf_counter() - started < 0.05  # no line waiting: returns at once
    np.testing.assert_array_equal(first.z, [0.5, -0.5])
    assert first.utterance is None
    # New correction: the prompt opens and z is zero until the line is in.
    stick.reading = DeviceReading(z=np.array([0.5, -0.5]), pressed=frozenset({"new_correction"}))
    typing = source.poll(None, None)
    assert console.prompting and "say> " in out.getvalue()
    np.testing.assert_array_equal(typing.z, [0.0, 0.0])
    np.testing.assert_array_equal(source.poll(None, None).z, [0.0, 0.0])
    stream.type_line("  no, to the left ")
    answered = _wait_for(lambda: u if (u := source.poll(None, None)).utterance else None)
    assert answered.utterance == "no, to the left"
    assert not console.prompting
    np.testing.assert_array_equal(source.poll(None, None).z, [0.5, -0.5])
    # An empty line cancels a prompt without an utterance.
    console.open_prompt()
    stream.type_line("")
    polled = _wait_for(lambda: (u if not console.prompting else None) if (u := source.poll(None, None)) else None)
    assert polled.utterance is None
    console.close()
    stream.writer.close()


def test_console_reader_thread_is_a_daemon():
    stream = _PipeStream()
    console = TerminalConsole(stream.reader, io.StringIO())
    assert any(t.name == "lilac-console" and t.daemon for t in threading.enumerate())
    console.close()
    stream.writer.close()
