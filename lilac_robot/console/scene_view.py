# Exercised by tests/test_console_browser.py, tests/test_console_parts.py
"""The live 3-D scene of the console page: the MuJoCo bodies through mjviser, and the control space.

mjviser turns every visible geom of a compiled MuJoCo model into viser meshes, once, and moves
them from `MjData.xpos/xmat` on each update. The console gives it its own copy of the model (it
rescales the model's visual options) and the base frame stays the page's world frame (z up, its
camera tracking off). In simulation each update reads the live `World.data` of the episode; on a
real arm (`show_joints`) the arm model is posed from the measured joint positions and gripper
width with forward kinematics, and no object is drawn (their poses are not known).

With `light=True` the robot is drawn from its collision hulls (MuJoCo geom group 3, about 3 200
triangles) instead of its visual meshes (group 2, about 240 000): a browser rendering WebGL in
software (no GPU, as headless Chromium here) spends ~0.5 s of its main thread on each frame of
the full meshes, long enough to starve the page's own input handling.

The control space is drawn with `teleop.display.control_space_glyphs`: straight arrows as viser
arrows, curved arrows as line segments with an arrow head on the last one, in the stick's colours.
"""

from __future__ import annotations

import copy
import threading
from typing import Final

import mujoco
import numpy as np

from lilac_robot.control.base import ControlSpace
from lilac_robot.teleop.display import ARROW_COLOURS, control_space_glyphs
from lilac_robot.world.scene_build import ARM_JOINTS, CAMERAS, FINGER_JOINTS

SHAFT_RADIUS_M: Final[float] = 0.004
HEAD_RADIUS_M: Final[float] = 0.011
HEAD_LENGTH_M: Final[float] = 0.025
ARC_THICKNESS_M: Final[float] = 0.006
_RGB: Final[np.ndarray] = (np.stack(ARROW_COLOURS)[:, :3] * 255).astype(np.uint8)
VISUAL_GROUP: Final[int] = 2
COLLISION_GROUP: Final[int] = 3
HULL_RGBA: Final[tuple[float, float, float, float]] = (0.86, 0.86, 0.88, 1.0)
_HIDDEN: Final[np.ndarray] = np.zeros((1, 2, 3), dtype=np.float32)


class SceneView:
    """A MuJoCo model's bodies and the control-space glyphs in one viser server's scene."""

    def __init__(self, server, model: mujoco.MjModel, *, light: bool = False) -> None:  # noqa: ANN001 -- viser.ViserServer, imported lazily
        from mjviser.scene import ViserMujocoScene

        self._server = server
        self._model = copy.deepcopy(model)
        if light:
            _draw_collision_hulls(self._model)
        self._data = mujoco.MjData(self._model)
        self._lock = threading.Lock()
        self._scene = ViserMujocoScene(server, self._model, num_envs=1)
        self._scene.camera_tracking_enabled = False
        self._arm_qpos = np.array([self._model.joint(name).qposadr[0] for name in ARM_JOINTS])
        self._finger_qpos = np.array([self._model.joint(name).qposadr[0] for name in FINGER_JOINTS])
        eye, target = CAMERAS["user"]
        server.initial_camera.position = eye
        server.initial_camera.look_at = target
        self._arrows = server.scene.add_arrows(
            "/control_space/arrows",
            _HIDDEN,
            _RGB[0],
            shaft_radius=SHAFT_RADIUS_M,
            head_radius=HEAD_RADIUS_M,
            head_length=HEAD_LENGTH_M,
            visible=False,
        )
        self._arcs = server.scene.add_line_segments(
            "/control_space/arcs", _HIDDEN, np.zeros((1, 2, 3), dtype=np.uint8), thickness=ARC_THICKNESS_M, visible=False
        )
        mujoco.mj_kinematics(self._model, self._data)
        self._scene.update_from_mjdata(self._data)

    def show_world(self, data: mujoco.MjData) -> None:
        """Move every body to where the simulation has it (`data` of the same scene model)."""
        with self._lock:
            self._scene.update_from_mjdata(data)

    def show_joints(self, joint_positions: np.ndarray, gripper_width_m: float) -> None:
        """Pose the arm from measured joints (7,) rad and the gripper width (m, both fingers)."""
        with self._lock:
            self._data.qpos[self._arm_qpos] = joint_positions
            self._data.qpos[self._finger_qpos] = max(float(gripper_width_m), 0.0) / 2.0
            mujoco.mj_kinematics(self._model, self._data)
            self._scene.update_from_mjdata(self._data)

    def show_control_space(self, space: ControlSpace | None, tcp_position_base: np.ndarray) -> int:
        """Draw the glyphs of `space` at the TCP (none when `space` is None); returns how many."""
        glyphs = control_space_glyphs(space, tcp_position_base)
        heads: list[list[np.ndarray]] = []
        head_colours: list[np.ndarray] = []
        arcs: list[np.ndarray] = []
        arc_colours: list[list[np.ndarray]] = []
        for glyph in glyphs:
            points = glyph.points.astype(np.float32)
            if glyph.curved:
                tangent = points[-1] - points[-2]
                heads.append([points[-1] - HEAD_LENGTH_M * tangent / max(float(np.linalg.norm(tangent)), 1e-9), points[-1]])
                arcs.extend(np.stack([points[:-1], points[1:]], axis=1))
                arc_colours.extend([[_RGB[glyph.row]] * 2] * (len(points) - 1))
            else:
                heads.append([points[0], points[-1]])
            head_colours.append(_RGB[glyph.row])
        with self._server.atomic():
            self._arrows.visible = bool(heads)
            if heads:
                self._arrows.points = np.asarray(heads, dtype=np.float32)
                self._arrows.colors = np.asarray(head_colours, dtype=np.uint8)
            self._arcs.visible = bool(arcs)
            if arcs:
                self._arcs.points = np.asarray(arcs, dtype=np.float32)
                self._arcs.colors = np.asarray(arc_colours, dtype=np.uint8)
        return len(glyphs)


def _draw_collision_hulls(model: mujoco.MjModel) -> None:
    """In a display copy of a model: hide the visual meshes (mjviser skips transparent geoms) and
    show the collision geoms in their place (mjviser draws groups 0-2)."""
    visual = model.geom_group == VISUAL_GROUP
    model.geom_rgba[visual, 3] = 0.0
    collision = (model.geom_group == COLLISION_GROUP) & (model.geom_rgba[:, 3] > 0)
    model.geom_group[collision] = VISUAL_GROUP
    model.geom_rgba[collision] = HULL_RGBA
