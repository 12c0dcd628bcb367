# Exercised by tests/test_console_parts.py
"""What the person sees: the control space as two arrows at the gripper, and the language status.

Each basis row i (the twist full deflection z_i = 1 gives: linear v_i in m/s, angular w_i in
rad/s) becomes one glyph at the TCP p (base frame), arrow 0 (stick right) red, arrow 1 (stick up)
green (`control_space_glyphs`):

* a translation, when |v_i| >= |w_i| * LEVER_ARM_M (a point LEVER_ARM_M = 0.1 m from the axis
  moves faster along v than around w): a straight arrow from p to p + L * v_i / v_ref, where
  v_ref = 0.1 m/s is drawn as L = 0.15 m, so arrow length shows speed;
* a rotation, otherwise: a curved arrow around the axis n = w_i / |w_i| through p, on the circle
  of radius R = 0.05 m perpendicular to n,
      c(t) = p + R (cos t u + sin t (n x u)),   t in [0, theta],   theta = clip(pi |w_i| / (1 rad/s), pi/9, 5 pi/3)
  (u perpendicular to n), so it turns the way the right-hand rule turns about n and its sweep
  shows the rate (0.5 rad/s sweeps a quarter turn); its head points along the tangent at c(theta).

The same glyphs go into the passive viewer's user scene, into offscreen frames and into the
browser console (`lilac_robot.console`); the text overlay (instruction, correction, exemplar,
alpha, mode, notices) is the viewer's text grid on screen and is drawn into offscreen frames with
Pillow, so saved videos show what the person saw.

The scene's MuJoCo world frame is the robot's base frame (`lilac_robot.world.scene`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lilac_robot.control.base import ControllerStatus, ControlSpace

ARROW_LENGTH_PER_MPS = 1.5  # m drawn per m/s: 0.1 m/s -> 0.15 m
LEVER_ARM_M = 0.1
ROTATION_RADIUS_M = 0.05
SWEEP_PER_RADPS = math.pi  # rad of arc drawn per rad/s
MIN_SWEEP_RAD, MAX_SWEEP_RAD = math.pi / 9, 5 * math.pi / 3
ARC_POINTS = 13
ARROW_WIDTH_M = 0.008
ARROW_COLOURS = (np.array([0.9, 0.15, 0.15, 0.9], dtype=np.float32), np.array([0.15, 0.8, 0.2, 0.9], dtype=np.float32))
"""RGBA of stick +x (right) and stick +y (up), the colours of the on-screen pads too."""


@dataclass(frozen=True)
class Glyph:
    """One basis row drawn at the TCP: a polyline (K, 3) in the base frame whose last segment
    carries the arrow head; `curved` for a rotation, `row` the basis row (0 stick x, 1 stick y)."""

    points: np.ndarray
    curved: bool
    row: int


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit `axis`."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[2]) > 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(axis, helper)
    return u / np.linalg.norm(u)


def control_space_glyphs(space: ControlSpace | None, tcp_position_base: np.ndarray) -> list[Glyph]:
    """The glyph of each basis row of `space` (module docstring); rows with no motion are left out."""
    if space is None:
        return []
    tcp = np.asarray(tcp_position_base, dtype=float)
    glyphs = []
    for row, twist in enumerate(np.asarray(space.basis_twist_base, dtype=float)):
        linear, angular = twist[:3], twist[3:]
        speed, rate = float(np.linalg.norm(linear)), float(np.linalg.norm(angular))
        if speed >= 1e-9 and speed >= rate * LEVER_ARM_M:
            glyphs.append(Glyph(np.stack([tcp, tcp + ARROW_LENGTH_PER_MPS * linear]), False, row))
        elif rate >= 1e-9:
            axis = angular / rate
            u = _perpendicular(axis)
            v = np.cross(axis, u)
            sweep = float(np.clip(SWEEP_PER_RADPS * rate, MIN_SWEEP_RAD, MAX_SWEEP_RAD))
            t = np.linspace(0.0, sweep, ARC_POINTS)[:, None]
            glyphs.append(Glyph(tcp + ROTATION_RADIUS_M * (np.cos(t) * u + np.sin(t) * v), True, row))
    return glyphs


def add_control_space_arrows(scene: mujoco.MjvScene, space: ControlSpace | None, tcp_position_base: np.ndarray) -> int:
    """Append the glyphs to `scene` as MuJoCo geoms (as far as it has room): a straight arrow, or
    capsules along the arc with an arrow on its last segment; return how many glyphs were added."""
    added = 0
    for glyph in control_space_glyphs(space, tcp_position_base):
        segments = len(glyph.points) - 1
        if scene.ngeom + segments > scene.maxgeom:
            continue
        rgba = ARROW_COLOURS[glyph.row]
        width = ARROW_WIDTH_M / 2 if glyph.curved else ARROW_WIDTH_M
        for k in range(segments):
            kind = mujoco.mjtGeom.mjGEOM_ARROW if k == segments - 1 else mujoco.mjtGeom.mjGEOM_CAPSULE
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(geom, kind, width, glyph.points[k], glyph.points[k + 1])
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
    rows.append(
        (
            "stick",
            "red: right, green: up"
            if space is not None
            else "policy acts on its own"
            if status.controller == "imitation"
            else "no control space yet",
        )
    )
    if status.message:
        rows.append(("note", status.message))
    return rows


def draw_text_overlay(frame: np.ndarray, rows: list[tuple[str, str]]) -> np.ndarray:
    """`frame` (H, W, 3) uint8 with the overlay rows drawn at the top left on a dark band, in a
    font of H / 40 pixels (at least 11)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    size = max(11, image.height // 40)
    font = ImageFont.load_default(size=size) if size > 11 else ImageFont.load_default()
    line_height = size + 3
    draw.rectangle([0, 0, image.width, 6 + line_height * len(rows)], fill=(0, 0, 0, 150))
    for i, (label, value) in enumerate(rows):
        draw.text((6, 3 + i * line_height), f"{label}: {value}", fill=(255, 255, 255, 255), font=font)
    return np.asarray(image)


class FollowCamera:
    """A free MuJoCo camera that keeps given points (the gripper first, the carried object, its
    target) in view: it looks at c, half way between the centre of their bounding box and the
    first point (the gripper, with the arrows, in the middle of the frame), from azimuth 225 deg (from the front
    left of the table, so the arm, behind the gripper, does not hide it; elevation -30 deg) at the distance
    d = max(1.2 m, 3 r), r half the box's diagonal; c and d are smoothed
    exponentially (0.2 of the way per frame) so the view does not jump."""

    AZIMUTH_DEG, ELEVATION_DEG, MIN_DISTANCE_M, SPREAD_FACTOR, SMOOTHING = 225.0, -30.0, 1.2, 3.0, 0.2

    def __init__(self) -> None:
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = self.AZIMUTH_DEG, self.ELEVATION_DEG
        self._aimed = False

    def aim(self, points: np.ndarray) -> mujoco.MjvCamera:
        """Point the camera at `points` (K, 3), base frame; returns it."""
        points = np.asarray(points, dtype=float)
        low, high = points.min(axis=0), points.max(axis=0)
        centre = (low + high + 2.0 * points[0]) / 4.0
        distance = max(self.MIN_DISTANCE_M, self.SPREAD_FACTOR * float(np.linalg.norm(high - low)) / 2.0)
        if self._aimed:
            centre = self.camera.lookat + self.SMOOTHING * (centre - self.camera.lookat)
            distance = self.camera.distance + self.SMOOTHING * (distance - self.camera.distance)
        self.camera.lookat[:] = centre
        self.camera.distance = distance
        self._aimed = True
        return self.camera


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
