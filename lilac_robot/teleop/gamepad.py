"""Gamepads through pygame (SDL): axis/button mapping from a JSON file, dead-band, axis scale.

Stick shaping, per axis, for a raw SDL value r in [-1, 1] with dead-band d in [0, 1) and scale k:

    u = 0                                   if |r| <= d
    u = sign(r) (|r| - d) / (1 - d)         otherwise          (continuous at |r| = d, 1 at |r| = 1)
    z = clip(k s u, -1, 1)                  s = -1 for an inverted axis (SDL's y points down)

A mapping file is JSON with any of the fields of `GamepadMapping` (unlisted fields keep the
preset's value), e.g. {"preset": "xbox", "dead_band": 0.15, "buttons": {"stop": 6}}. Presets:
"xbox" (Xbox 360/One pads and the Logitech F310 with its switch on X, SDL's xpad layout) and
"f310-directinput" (the F310 switched to D). Without a file the preset follows the pad's name.
Buttons count as pressed on their SDL button-down event, so a tap shorter than a control period
is not missed. Unplugging the pad raises `InputDeviceLost`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.teleop.human import DeviceReading
from lilac_robot.teleop.input import BUTTONS, InputDeviceLost


@dataclass(frozen=True)
class GamepadMapping:
    """Which SDL axes and buttons mean what. Indices are SDL joystick indices."""

    axis_x: int = 0
    axis_y: int = 1
    invert_x: bool = False
    invert_y: bool = True
    dead_band: float = 0.1
    scale: float = 1.0
    buttons: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.0 <= self.dead_band < 1.0:
            raise UserInputError(f"the gamepad dead_band must be in [0, 1), got {self.dead_band}; fix the mapping file")
        if not self.scale > 0:
            raise UserInputError(f"the gamepad scale must be positive, got {self.scale}; fix the mapping file")
        unknown = sorted(set(self.buttons) - set(BUTTONS))
        if unknown:
            raise UserInputError(f"unknown gamepad button name {unknown[0]!r} in the mapping; use any of: {', '.join(BUTTONS)}")

    def shape_axis(self, raw: float, invert: bool) -> float:
        """Dead-band, rescale, invert and scale one raw axis value (see the module docstring)."""
        magnitude = abs(raw)
        if magnitude <= self.dead_band:
            return 0.0
        shaped = np.sign(raw) * (min(magnitude, 1.0) - self.dead_band) / (1.0 - self.dead_band)
        return float(np.clip((-1.0 if invert else 1.0) * self.scale * shaped, -1.0, 1.0))

    def stick(self, axes: list[float]) -> np.ndarray:
        """z (2,) from the raw SDL axis values."""
        return np.array([self.shape_axis(axes[self.axis_x], self.invert_x), self.shape_axis(axes[self.axis_y], self.invert_y)])

    def button_name(self, sdl_button: int) -> str | None:
        """The logical button an SDL button index is mapped to, if any."""
        for name, index in self.buttons.items():
            if index == sdl_button:
                return name
        return None


PRESETS: dict[str, GamepadMapping] = {
    "xbox": GamepadMapping(
        buttons={"gripper_toggle": 0, "end_correction": 1, "new_correction": 2, "cycle_mode": 3, "takeover": 4, "stop": 7}
    ),
    "f310-directinput": GamepadMapping(
        axis_y=1, buttons={"gripper_toggle": 1, "end_correction": 2, "new_correction": 0, "cycle_mode": 3, "takeover": 4, "stop": 9}
    ),
}


def preset_for(device_name: str) -> str:
    """The preset a pad's name suggests: the F310 in DirectInput mode names itself "Logitech Dual Action"."""
    return "f310-directinput" if "dual action" in device_name.lower() else "xbox"


def load_mapping(path: Path | None, device_name: str = "") -> GamepadMapping:
    """The mapping in `path` over its preset (see the module docstring), or the name's preset."""
    if path is None:
        return PRESETS[preset_for(device_name)]
    try:
        spec: dict[str, Any] = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserInputError(f"no gamepad mapping file at {path}; pass an existing JSON file to --gamepad-config") from None
    except json.JSONDecodeError as error:
        raise UserInputError(f"the gamepad mapping {path} is not valid JSON ({error.msg} at line {error.lineno}); fix it") from None
    preset_name = spec.pop("preset", preset_for(device_name))
    if preset_name not in PRESETS:
        raise UserInputError(f"unknown gamepad preset {preset_name!r} in {path}; use one of: {', '.join(PRESETS)}")
    preset = PRESETS[preset_name]
    known = set(GamepadMapping.__dataclass_fields__)
    unknown = sorted(set(spec) - known)
    if unknown:
        raise UserInputError(f"unknown field {unknown[0]!r} in the gamepad mapping {path}; use: preset, {', '.join(sorted(known))}")
    buttons = {**preset.buttons, **spec.pop("buttons", {})}
    return replace(preset, buttons=buttons, **spec)


def readings_from_events(events: list[Any], mapping: GamepadMapping, instance_id: int) -> tuple[frozenset[str], bool]:
    """(logical buttons pressed, whether the pad was removed) from a batch of pygame events."""
    import pygame

    pressed: set[str] = set()
    removed = False
    for event in events:
        if getattr(event, "instance_id", None) != instance_id:
            continue
        if event.type == pygame.JOYBUTTONDOWN and (name := mapping.button_name(event.button)) is not None:
            pressed.add(name)
        elif event.type == pygame.JOYDEVICEREMOVED:
            removed = True
    return frozenset(pressed), removed


class Gamepad:
    """The first (or `index`-th) SDL joystick as a `Device`."""

    def __init__(self, mapping_path: Path | None = None, index: int = 0) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
        import pygame

        self._pygame = pygame
        pygame.display.init()  # SDL delivers joystick events through the video subsystem's queue
        pygame.joystick.init()
        pygame.event.pump()
        count = pygame.joystick.get_count()
        if count <= index:
            raise UserInputError(f"no gamepad found (SDL sees {count}); plug one in, or use --input keyboard")
        self._joystick = pygame.joystick.Joystick(index)
        self.name = self._joystick.get_name()
        self.mapping = load_mapping(mapping_path, self.name)
        needed = max([self.mapping.axis_x, self.mapping.axis_y])
        if needed >= self._joystick.get_numaxes():
            raise UserInputError(
                f"the gamepad {self.name!r} has {self._joystick.get_numaxes()} axes, the mapping uses axis {needed}; fix the mapping file"
            )
        self._instance_id = self._joystick.get_instance_id()
        self._closed = False

    def read(self) -> DeviceReading:
        pygame = self._pygame
        pressed, removed = readings_from_events(pygame.event.get(), self.mapping, self._instance_id)  # get() pumps SDL
        if removed:
            raise InputDeviceLost(f"the gamepad {self.name!r} was disconnected")
        axes = [self._joystick.get_axis(i) for i in range(self._joystick.get_numaxes())]
        return DeviceReading(z=self.mapping.stick(axes), pressed=pressed)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._pygame.joystick.quit()
