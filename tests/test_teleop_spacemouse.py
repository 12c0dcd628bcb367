"""The SpaceMouse device. No SpaceMouse (and no pyspacemouse, an optional extra) is on this
machine, so after the real "not installed" refusal the driver module is a stand-in with
pyspacemouse's calls (open, read -> state with x, y, buttons; close): a mock, because no real
device can run here."""

from __future__ import annotations

import importlib.util
import sys
import types
from collections.abc import Iterator

import numpy as np
import pytest

from lilac_robot.errors import UserInputError
from lilac_robot.teleop.input import InputDeviceLost
from lilac_robot.teleop.spacemouse import SpaceMouse


def test_without_pyspacemouse_the_device_says_how_to_install_it() -> None:
    if importlib.util.find_spec("pyspacemouse") is not None:
        pytest.skip("pyspacemouse is installed here, so the refusal cannot happen")
    with pytest.raises(UserInputError, match=r"lilac-robot\[spacemouse\]"):
        SpaceMouse()


class _Driver(types.ModuleType):
    """Stand-in for pyspacemouse: replays states, None when the device stops answering."""

    def __init__(self, states: list[object | None], found: bool = True) -> None:
        super().__init__("pyspacemouse")
        self.states, self.found, self.closed = iter(states), found, 0

    def open(self) -> bool:
        return self.found

    def read(self) -> object | None:
        return next(self.states)

    def close(self) -> None:
        self.closed += 1


def _state(x: float, y: float, buttons: list[int]) -> object:
    return types.SimpleNamespace(x=x, y=y, buttons=buttons)


@pytest.fixture
def driver(monkeypatch: pytest.MonkeyPatch) -> Iterator[_Driver]:
    stand_in = _Driver([_state(0.02, -0.6, [0, 0]), _state(1.4, 0.3, [1, 0]), _state(0.5, 0.5, [1, 1]), None])
    monkeypatch.setitem(sys.modules, "pyspacemouse", stand_in)
    yield stand_in


def test_readings_have_a_dead_band_clip_to_the_unit_square_and_report_button_presses_once(driver: _Driver) -> None:
    device = SpaceMouse(dead_band=0.05)
    first, second, third = device.read(), device.read(), device.read()
    np.testing.assert_array_equal(first.z, [0.0, -0.6])
    np.testing.assert_array_equal(second.z, [1.0, 0.3])
    assert (first.pressed, second.pressed, third.pressed) == (frozenset(), {"gripper_toggle"}, {"new_correction"})
    with pytest.raises(InputDeviceLost, match="stopped answering"):
        device.read()
    device.close()
    device.close()
    assert driver.closed == 1


def test_no_device_found_is_one_sentence(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyspacemouse", _Driver([], found=False))
    with pytest.raises(UserInputError, match="no SpaceMouse found"):
        SpaceMouse()
