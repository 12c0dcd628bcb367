# Exercised by tests/test_safety.py, tests/test_safety_geometry.py
"""The collision geometry the safety filter keeps in the workspace, as points: what the flange
carries (in the TCP frame) and the two wrist links next to it (each in its own frame).

Link 7, the Franka Hand and its two fingers are rigid in the tool-centre-point (TCP) frame, except
that each finger slides 0 .. 0.04 m along the hand's y axis. Their shapes come from the FR3 MJCF and
meshes of the installed franky-sim package, exactly as the simulated scene collides them
(`world.scene_build.build_arm_model`: franky-sim's collision meshes of `fr3_link7`, `hand`,
`left_finger` and `right_finger`, with each fingertip's pad boxes merged into one box):

* the arm is posed at the home configuration and every collision geom's vertices (a box's 8
  corners) are expressed in the model's `tcp` site frame (which equals the analytic FK's TCP,
  `kinematics.tcp_transform`, to 1e-7);
* the fingers are taken at both ends of their stroke, 0 and 0.04 m: a translated convex set sweeps
  the hull of its two ends, so the result holds whatever the gripper does;
* the points are reduced to the vertices of their convex hull. MuJoCo collides a mesh as its
  convex hull, and a convex set lies inside an axis-aligned box exactly when its hull's vertices do,
  so these ~100 points bound the geometry with no conservatism.

The wrist links 5 and 6 (`WRIST_LINKS`) turn against the flange with joints 6 and 7, so their
hull vertices are kept in each link's own frame (the modified-DH frame of `kinematics.link_transforms`,
which is the MJCF body frame): with the hand tilted towards the table, link 5 reaches it first.

Units: metres; the flange's points in the TCP frame (z from the flange towards the fingertips, y
along the fingers' motion), each wrist link's in that link's frame.
"""

from __future__ import annotations

import functools
from typing import Final

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from lilac_robot.world.arm import HOME_JOINT_POSITIONS

FLANGE_BODIES: Final[tuple[str, ...]] = ("fr3_link7", "hand", "left_finger", "right_finger")
"""The FR3 model's bodies rigid with the flange (the fingers up to their slide)."""
FINGER_STROKE_M: Final[tuple[float, float]] = (0.0, 0.04)
"""Each finger joint's range in the FR3 MJCF, m."""
WRIST_LINKS: Final[tuple[int, ...]] = (5, 6)
"""The FR3 links before the flange that come down to the table with the hand tilted towards it, as
link numbers i (the MJCF body `fr3_link<i>`, index i - 1 of `kinematics.link_transforms`)."""


def _pose_at_home(model: mujoco.MjModel, data: mujoco.MjData, finger_opening_m: float) -> None:
    """Pose the FR3 arm model at the home configuration with each finger joint at `finger_opening_m`."""
    data.qpos[:] = model.qpos0
    data.qpos[: len(HOME_JOINT_POSITIONS)] = HOME_JOINT_POSITIONS
    for name in ("finger_joint1", "finger_joint2"):
        data.qpos[model.joint(name).qposadr[0]] = finger_opening_m
    mujoco.mj_kinematics(model, data)


def collision_vertices_tcp(model: mujoco.MjModel, data: mujoco.MjData, finger_opening_m: float) -> np.ndarray:
    """(N, 3) vertices of every collision geom of `FLANGE_BODIES` in the `tcp` site frame, m.

    `model` is the FR3 arm model (`world.scene_build.build_arm_model`), posed here at the home
    configuration with each finger joint at `finger_opening_m`; `data` is overwritten.
    """
    _pose_at_home(model, data, finger_opening_m)
    site = model.site("tcp").id
    tcp_rotation, tcp_position = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]
    return (collision_vertices_world(model, data, FLANGE_BODIES) - tcp_position) @ tcp_rotation


def collision_vertices_world(model: mujoco.MjModel, data: mujoco.MjData, body_names: tuple[str, ...]) -> np.ndarray:
    """(N, 3) vertices of every collision geom of the bodies `body_names` as `data` places them, m,
    world frame (a mesh's own vertices, a box's 8 corners)."""
    bodies = {model.body(name).id for name in body_names}
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    vertices = []
    for geom in range(model.ngeom):
        if model.geom_bodyid[geom] not in bodies or not (model.geom_contype[geom] or model.geom_conaffinity[geom]):
            continue
        if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[geom]
            start = model.mesh_vertadr[mesh]
            local = model.mesh_vert[start : start + model.mesh_vertnum[mesh]].astype(float)
        elif model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX:
            local = corners * model.geom_size[geom]
        else:
            raise ValueError(f"geom {model.geom(geom).name!r} has type {model.geom_type[geom]}; only meshes and boxes are handled")
        vertices.append(data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T)
    return np.vstack(vertices)


@functools.lru_cache(maxsize=1)
def flange_geometry_points_tcp() -> np.ndarray:
    """(N, 3) convex-hull vertices of the flange-carried collision geometry in the TCP frame, m (read-only)."""
    from lilac_robot.world.scene_build import build_arm_model

    model = build_arm_model()
    data = mujoco.MjData(model)
    vertices = np.vstack([collision_vertices_tcp(model, data, opening) for opening in FINGER_STROKE_M])
    points = vertices[ConvexHull(vertices).vertices]
    points.setflags(write=False)
    return points


@functools.lru_cache(maxsize=1)
def wrist_geometry_points_link() -> tuple[np.ndarray, ...]:
    """Per link of `WRIST_LINKS`, (N_i, 3) convex-hull vertices of its collision geometry in that
    link's own frame, m (read-only)."""
    from lilac_robot.world.scene_build import build_arm_model

    model = build_arm_model()
    data = mujoco.MjData(model)
    _pose_at_home(model, data, FINGER_STROKE_M[0])
    hulls = []
    for link in WRIST_LINKS:
        body = data.body(f"fr3_link{link}")
        vertices = (collision_vertices_world(model, data, (body.name,)) - body.xpos) @ body.xmat.reshape(3, 3)
        points = vertices[ConvexHull(vertices).vertices]
        points.setflags(write=False)
        hulls.append(points)
    return tuple(hulls)
