"""What the person sees: the control space as two arrows at the gripper, and the language status.

Arrow i starts at the TCP p (base frame) and ends at p + L * v_i / v_ref, where v_i is the linear
part (m/s) of basis row i (the twist full deflection z_i = 1 gives) and v_ref = 0.1 m/s is drawn
as L = 0.15 m, so arrow length shows speed. Arrow 0 (stick right) is red, arrow 1 (stick up) green.
A basis row that is purely rotational is drawn as a short arrow along its rotation axis, thinner.
The same arrows go into the passive viewer's user scene and into offscreen frames; the text
overlay (instruction, correction, exemplar, alpha, mode, notices) is the viewer's text grid on
screen and is drawn into offscreen frames with Pillow, so saved videos show what the person saw.

The scene's MuJoCo world frame is the robot's base frame (`lilac_robot.world.scene`).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from lilac_robot.control.base import ControllerStatus, ControlSpace

ARROW_LENGTH_PER_MPS = 1.5  # m drawn per m/s: 0.1 m/s -> 0.15 m
ROTATION_ARROW_LENGTH_PER_RADPS = 0.08
ARROW_WIDTH_M = 0.008
ARROW_COLOURS = (np.array([0.9, 0.15, 0.15, 0.9], dtype=np.float32), np.array([0.15, 0.8, 0.2, 0.9], dtype=np.float32))


def arrow_endpoints(space: ControlSpace, tcp_position_base: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(start, end, width) in the base (= MuJoCo world) frame for each basis row (see the module docstring)."""
    arrows = []
    for row in np.asarray(space.basis_twist_base, dtype=float):
        linear, angular = row[:3], row[3:]
        if np.linalg.norm(linear) >= 1e-9:
            arrows.append((tcp_position_base, tcp_position_base + ARROW_LENGTH_PER_MPS * linear, ARROW_WIDTH_M))
        elif np.linalg.norm(angular) >= 1e-9:
            arrows.append((tcp_position_base, tcp_position_base + ROTATION_ARROW_LENGTH_PER_RADPS * angular, ARROW_WIDTH_M / 2))
        else:
            arrows.append((tcp_position_base, tcp_position_base, 0.0))
    return arrows


def add_control_space_arrows(scene: mujoco.MjvScene, space: ControlSpace | None, tcp_position_base: np.ndarray) -> int:
    """Append the two arrows to `scene` (as far as it has room); return how many were added."""
    if space is None:
        return 0
    added = 0
    for (start, end, width), rgba in zip(arrow_endpoints(space, np.asarray(tcp_position_base, dtype=float)), ARROW_COLOURS):
        if width == 0.0 or scene.ngeom >= scene.maxgeom:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, start, end)
        scene.ngeom += 1
        added += 1
    return added


def status_lines(status: ControllerStatus, space: ControlSpace | None) -> list[tuple[str, str]]:
    """(label, value) rows of the text overlay."""
    rows = [("controller", status.controller)]
    if status.instruction is not None:
        rows.append(("instruction", status.instruction))
    if status.correction is not None:
        rows.append(("correction", status.correction))
    if status.exemplar is not None:
        rows.append(("exemplar", status.exemplar))
    if status.alpha is not None:
        rows.append(("alpha", f"{status.alpha:g}"))
    if status.mode is not None:
        rows.append(("mode", status.mode))
    rows.append(("stick", "red: right, green: up" if space is not None else "policy acts on its own" if status.controller == "imitation" else "no control space yet"))
    if status.message:
        rows.append(("note", status.message))
    return rows


def draw_text_overlay(frame: np.ndarray, rows: list[tuple[str, str]]) -> np.ndarray:
    """`frame` (H, W, 3) uint8 with the overlay rows drawn at the top left on a dark band."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    line_height = 14
    draw.rectangle([0, 0, image.width, 6 + line_height * len(rows)], fill=(0, 0, 0, 150))
    for i, (label, value) in enumerate(rows):
        draw.text((6, 3 + i * line_height), f"{label}: {value}", fill=(255, 255, 255, 255))
    return np.asarray(image)


class OverlayRenderer:
    """Offscreen frames of the scene with the control-space arrows and the status overlay."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, *, width: int = 640, height: int = 480, camera: Any = "user") -> None:
        self._data = data
        self.width, self.height = width, height
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        self._camera = camera

    def render(self, tcp_position_base: np.ndarray, space: ControlSpace | None, status: ControllerStatus) -> np.ndarray:
        """One (H, W, 3) uint8 frame."""
        self._renderer.update_scene(self._data, camera=self._camera)
        add_control_space_arrows(self._renderer.scene, space, tcp_position_base)
        return draw_text_overlay(self._renderer.render(), status_lines(status, space))

    def close(self) -> None:
        self._renderer.close()
