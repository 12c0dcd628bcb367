# Exercised by tests/test_world_scene.py, tests/test_world_tasks.py
"""The task objects: names, real-world sizes and masses, and their MuJoCo geometry.

Every object is a free body built from primitive geoms (boxes, capsules, cylinders, spheres) so
collisions stay cheap; containers are a bottom plate plus a ring of wall boxes. Body frames sit at
the centre of each object's footprint on its supporting surface (z = 0 is the object's bottom),
except the banana, whose frame is at the middle of its central segment on the table.

| object   | colour          | size (m)                                        | mass (kg) |
| -------- | --------------- | ----------------------------------------------- | --------- |
| banana   | yellow          | 0.19 long (3-capsule arc), 0.036 thick          | 0.12      |
| basket   | purple + green  | 0.28 x 0.20 x 0.10; handle bars 0.03 above the  | 0.30      |
|          |                 | two end walls                                   |           |
| bowl     | green           | 0.15 dia x 0.06 tall                            | 0.15      |
| pedestal | grey            | 0.10 dia x 0.10 tall (cylinder)                 | 0.40      |
| cup      | blue            | 0.07 dia x 0.10 tall (*)                        | 0.10      |
| mug      | black           | 0.09 dia x 0.10 tall, handle on +y side          | 0.30      |
| tray     | black           | 0.40 x 0.30 x 0.02                              | 0.60      |
| marbles  | orange          | 8 spheres 0.016 dia, in the cup (*2)            | 0.005 ea. |

(*2) free to move in x, y, z; frictionless, so never spinning (see `add_marbles`).

(*) the real cup is ~0.08 m across; the simulated one is 0.07 m so the Franka Hand (fingers open
to 0.08 m) closes around it with a few millimetres to spare on each side.

Collision filtering (MuJoCo contype/conaffinity bits): robot geoms (contype 2, conaffinity 1)
touch the scene but not each other (no arm self-contacts); scene geoms (1, 3) touch everything;
marbles (4, 5) touch the scene and each other but not the robot, which keeps the many marble
contacts cheap and cannot change a pour's outcome (the hand never enters a container).
The cup has two collision layers: its wall boxes and bottom (8, 5) hold the marbles and stand on
the scene but do not touch the robot; the robot touches its *skin* instead, one solid massless
cylinder over the walls' outside (0, 2) that touches nothing else. A finger pressing the
12-sided wall made up to 8 box-box contacts (4 constraint rows each) with the two boxes under its
pad; against the skin it makes one, which roughly halves the cost of a simulated step while the
cup is held.

Object positions enter model states in `TRACKED_OBJECTS` order (3 numbers each, base frame,
metres); datasets record the order they were written with in their metadata.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import mujoco
import numpy as np

from lilac_robot.world import rotations

TRACKED_OBJECTS: Final[tuple[str, ...]] = ("banana", "basket", "bowl", "pedestal", "cup", "mug", "tray")

NUM_MARBLES: Final[int] = 8
MARBLE_RADIUS_M: Final[float] = 0.008
MARBLE_MASS_KG: Final[float] = 0.005


def marble_name(index: int) -> str:
    """Body name of marble `index` (0-based)."""
    return f"marble{index}"


def marble_joint_name(index: int, axis: str) -> str:
    """Name of marble `index`'s slide joint along base `axis` ('x', 'y' or 'z'; see `add_marbles`)."""
    return f"{marble_name(index)}_{axis}"


# Collision bits, see the module docstring.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
SCENE_CONTYPE, SCENE_CONAFFINITY = 1, 3
MARBLE_CONTYPE, MARBLE_CONAFFINITY = 4, 5
CUP_WALL_CONTYPE, CUP_WALL_CONAFFINITY = 8, 5
CUP_SKIN_CONTYPE, CUP_SKIN_CONAFFINITY = 0, 2


@dataclass(frozen=True)
class ContainerShape:
    """An open cylinder: outer radius, height, wall and bottom thickness (m)."""

    outer_radius: float
    height: float
    wall: float
    bottom: float

    @property
    def inner_radius(self) -> float:
        return self.outer_radius - self.wall


BANANA_RADIUS_M: Final[float] = 0.018
BANANA_SEGMENT_HALF_M: Final[float] = 0.027  # half length of each capsule's cylinder part
BANANA_BEND_RAD: Final[float] = math.radians(22.0)  # end segments turn towards body +y
BANANA_MASS_KG: Final[float] = 0.12

BASKET_SIZE_M: Final[tuple[float, float, float]] = (0.28, 0.20, 0.10)
BASKET_WALL_M: Final[float] = 0.008
BASKET_HANDLE_RADIUS_M: Final[float] = 0.008
BASKET_HANDLE_HALF_LENGTH_M: Final[float] = 0.04
BASKET_HANDLE_HEIGHT_M: Final[float] = 0.13  # handle bar axis above the basket's bottom
BASKET_MASS_KG: Final[float] = 0.30

BOWL: Final[ContainerShape] = ContainerShape(outer_radius=0.075, height=0.06, wall=0.005, bottom=0.006)
BOWL_MASS_KG: Final[float] = 0.15
PEDESTAL_RADIUS_M: Final[float] = 0.05
PEDESTAL_HEIGHT_M: Final[float] = 0.10
PEDESTAL_MASS_KG: Final[float] = 0.40

CUP: Final[ContainerShape] = ContainerShape(outer_radius=0.035, height=0.10, wall=0.004, bottom=0.006)
CUP_MASS_KG: Final[float] = 0.10

MUG: Final[ContainerShape] = ContainerShape(outer_radius=0.045, height=0.10, wall=0.005, bottom=0.008)
MUG_MASS_KG: Final[float] = 0.30

TRAY_SIZE_M: Final[tuple[float, float, float]] = (0.40, 0.30, 0.02)
TRAY_MASS_KG: Final[float] = 0.60

OBJECT_FRICTION: Final[tuple[float, float, float]] = (1.0, 0.01, 0.001)

# Footprint half-extents (m) along the object's own x and y, for non-overlap checks of layouts.
FOOTPRINT_HALF_M: Final[dict[str, tuple[float, float]]] = {
    "banana": (0.10, 0.05),
    "basket": (BASKET_SIZE_M[0] / 2, BASKET_SIZE_M[1] / 2),
    "bowl": (BOWL.outer_radius, BOWL.outer_radius),
    "cup": (CUP.outer_radius, CUP.outer_radius),
    "mug": (MUG.outer_radius, MUG.outer_radius + 0.03),
    "tray": (TRAY_SIZE_M[0] / 2, TRAY_SIZE_M[1] / 2),
}

STAND_OVERHANG_M: Final[float] = 0.02
"""How far a stand (`scene_build.add_stands`) reaches beyond its object's footprint on each side, m."""


def stand_half_extents_m(placed: str) -> tuple[float, float]:
    """Half extents (m) along the placed object's own x and y of the stand under it: its footprint
    (the pedestal's own, not the bowl's above it) plus `STAND_OVERHANG_M`."""
    if placed == "pedestal":
        return PEDESTAL_RADIUS_M + STAND_OVERHANG_M, PEDESTAL_RADIUS_M + STAND_OVERHANG_M
    half_x, half_y = FOOTPRINT_HALF_M[placed]
    return half_x + STAND_OVERHANG_M, half_y + STAND_OVERHANG_M


RGBA: Final[dict[str, tuple[float, float, float, float]]] = {
    "banana": (0.95, 0.82, 0.15, 1.0),
    "basket": (0.50, 0.22, 0.62, 1.0),
    "handle": (0.15, 0.65, 0.25, 1.0),
    "bowl": (0.30, 0.70, 0.30, 1.0),
    "pedestal": (0.60, 0.60, 0.62, 1.0),
    "cup": (0.15, 0.35, 0.85, 1.0),
    "mug": (0.08, 0.08, 0.08, 1.0),
    "tray": (0.05, 0.05, 0.05, 1.0),
    "marble": (0.95, 0.50, 0.10, 1.0),
}


class _GeomAdder:
    """Adds scene geoms to one body with a common colour, friction and collision bits.

    Geom masses are set from a total: each geom gets total_mass * (its volume / all volumes), so the
    object weighs what the table says and its inertia follows its shape.
    """

    def __init__(
        self,
        body: mujoco.MjsBody,
        rgba: tuple[float, float, float, float],
        contype: int = SCENE_CONTYPE,
        conaffinity: int = SCENE_CONAFFINITY,
    ):
        self.body = body
        self.rgba = rgba
        self.contype = contype
        self.conaffinity = conaffinity
        self._geoms: list[tuple[mujoco.MjsGeom, float]] = []

    def add(
        self,
        geom_type: mujoco.mjtGeom,
        size: tuple[float, ...],
        pos: tuple[float, float, float],
        quat: np.ndarray | None = None,
        rgba: tuple[float, float, float, float] | None = None,
        name: str = "",
    ) -> mujoco.MjsGeom:
        geom = self.body.add_geom()
        if name:
            geom.name = name
        geom.type = geom_type
        padded = list(size) + [0.0] * (3 - len(size))
        geom.size = padded
        geom.pos = list(pos)
        if quat is not None:
            geom.quat = list(quat)
        geom.rgba = list(rgba or self.rgba)
        geom.friction = list(OBJECT_FRICTION)
        geom.contype = self.contype
        geom.conaffinity = self.conaffinity
        geom.condim = 3
        self._geoms.append((geom, _volume(geom_type, padded)))
        return geom

    def set_total_mass(self, mass_kg: float) -> None:
        total_volume = sum(v for _, v in self._geoms)
        for geom, volume in self._geoms:
            geom.mass = mass_kg * volume / total_volume


def _volume(geom_type: mujoco.mjtGeom, size: list[float]) -> float:
    if geom_type == mujoco.mjtGeom.mjGEOM_BOX:
        return 8.0 * size[0] * size[1] * size[2]
    if geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return math.pi * size[0] ** 2 * 2.0 * size[1]
    if geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return math.pi * size[0] ** 2 * 2.0 * size[1] + 4.0 / 3.0 * math.pi * size[0] ** 3
    if geom_type == mujoco.mjtGeom.mjGEOM_SPHERE:
        return 4.0 / 3.0 * math.pi * size[0] ** 3
    raise ValueError(f"no volume formula for geom type {geom_type}")


def _free_body(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody:
    body = spec.worldbody.add_body()
    body.name = name
    body.add_freejoint().name = f"{name}_free"
    return body


def _add_container_walls(adder: _GeomAdder, shape: ContainerShape, segments: int, base_z: float = 0.0) -> None:
    """Bottom disc plus `segments` wall boxes on a ring.

    Each box is as wide as the polygon its mid-planes form (half width r_mid tan(pi / segments)),
    so neighbours meet on the mid-line and overlap towards the inside: nothing slips through, the
    inside is a clean polygon, and outside each box's corners stay behind its neighbours' faces
    (a finger pressing one face touches that box alone).
    """
    adder.add(mujoco.mjtGeom.mjGEOM_CYLINDER, (shape.outer_radius, shape.bottom / 2), (0.0, 0.0, base_z + shape.bottom / 2))
    ring_radius = shape.outer_radius - shape.wall / 2
    half_width = ring_radius * math.tan(math.pi / segments)
    # Walls start half-way up the bottom disc: they seal against it but never touch the table,
    # which would add four contacts per wall box.
    wall_bottom = base_z + shape.bottom / 2
    half_height = (shape.height - shape.bottom / 2) / 2
    for i in range(segments):
        angle = 2.0 * math.pi * i / segments
        adder.add(
            mujoco.mjtGeom.mjGEOM_BOX,
            (shape.wall / 2, half_width, half_height),
            (ring_radius * math.cos(angle), ring_radius * math.sin(angle), wall_bottom + half_height),
            rotations.about_z(angle),
        )


def add_banana(spec: mujoco.MjSpec) -> None:
    """Three capsules in a horizontal arc; the central one lies along body x."""
    adder = _GeomAdder(_free_body(spec, "banana"), RGBA["banana"])
    r, half = BANANA_RADIUS_M, BANANA_SEGMENT_HALF_M
    adder.add(mujoco.mjtGeom.mjGEOM_CAPSULE, (r, half), (0.0, 0.0, r), rotations.from_axis_angle(np.array([0.0, 1.0, 0.0]), math.pi / 2))
    for sign in (-1.0, 1.0):
        direction = np.array([sign * math.cos(BANANA_BEND_RAD), math.sin(BANANA_BEND_RAD), 0.0])
        centre = np.array([sign * half, 0.0, r]) + direction * half
        # Capsule axis is local z: rotate z onto `direction` (a rotation about the y axis, then yaw).
        yaw = math.atan2(direction[1], direction[0])
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, rotations.about_z(yaw), rotations.from_axis_angle(np.array([0.0, 1.0, 0.0]), math.pi / 2))
        adder.add(mujoco.mjtGeom.mjGEOM_CAPSULE, (r, half), tuple(centre), quat)
    adder.set_total_mass(BANANA_MASS_KG)


def add_basket(spec: mujoco.MjSpec) -> None:
    """Open box; over each end wall (+-x) a green handle bar along y on two short posts."""
    adder = _GeomAdder(_free_body(spec, "basket"), RGBA["basket"])
    lx, ly, lz = (s / 2 for s in BASKET_SIZE_M)
    t = BASKET_WALL_M / 2
    adder.add(mujoco.mjtGeom.mjGEOM_BOX, (lx, ly, t), (0.0, 0.0, t))
    wall_half = lz - t / 2  # walls start half-way up the floor plate, clear of the table
    for sign in (-1.0, 1.0):
        adder.add(mujoco.mjtGeom.mjGEOM_BOX, (t, ly, wall_half), (sign * (lx - t), 0.0, lz + t / 2))
        adder.add(mujoco.mjtGeom.mjGEOM_BOX, (lx, t, wall_half), (0.0, sign * (ly - t), lz + t / 2))
    post_half = (BASKET_HANDLE_HEIGHT_M - BASKET_SIZE_M[2]) / 2
    for sign in (-1.0, 1.0):
        adder.add(
            mujoco.mjtGeom.mjGEOM_CAPSULE,
            (BASKET_HANDLE_RADIUS_M, BASKET_HANDLE_HALF_LENGTH_M),
            (sign * basket_handle_x(), 0.0, BASKET_HANDLE_HEIGHT_M),
            rotations.from_axis_angle(np.array([1.0, 0.0, 0.0]), math.pi / 2),
            rgba=RGBA["handle"],
        )
        for side in (-1.0, 1.0):
            adder.add(
                mujoco.mjtGeom.mjGEOM_BOX,
                (t, 0.005, post_half),
                (sign * basket_handle_x(), side * BASKET_HANDLE_HALF_LENGTH_M, BASKET_SIZE_M[2] + post_half),
                rgba=RGBA["handle"],
            )
    adder.set_total_mass(BASKET_MASS_KG)


def basket_handle_x() -> float:
    """x (basket frame) of the +x handle bar's axis: straight above the end wall."""
    return BASKET_SIZE_M[0] / 2 - BASKET_WALL_M / 2


def add_bowl_and_pedestal(spec: mujoco.MjSpec) -> None:
    """A cylinder pedestal and the bowl (free, standing on it)."""
    pedestal = _GeomAdder(_free_body(spec, "pedestal"), RGBA["pedestal"])
    pedestal.add(mujoco.mjtGeom.mjGEOM_CYLINDER, (PEDESTAL_RADIUS_M, PEDESTAL_HEIGHT_M / 2), (0.0, 0.0, PEDESTAL_HEIGHT_M / 2))
    pedestal.set_total_mass(PEDESTAL_MASS_KG)
    bowl = _GeomAdder(_free_body(spec, "bowl"), RGBA["bowl"])
    _add_container_walls(bowl, BOWL, segments=16)
    bowl.set_total_mass(BOWL_MASS_KG)


def add_cup(spec: mujoco.MjSpec) -> None:
    """Walls and bottom for the scene and the marbles, a skin for the robot (module docstring)."""
    body = _free_body(spec, "cup")
    cup = _GeomAdder(body, RGBA["cup"], CUP_WALL_CONTYPE, CUP_WALL_CONAFFINITY)
    _add_container_walls(cup, CUP, segments=12)
    cup.set_total_mass(CUP_MASS_KG)
    skin = body.add_geom()
    skin.name = "cup_skin"
    skin.type = mujoco.mjtGeom.mjGEOM_CYLINDER
    skin.size = [CUP.outer_radius, CUP.height / 2, 0.0]
    skin.pos = [0.0, 0.0, CUP.height / 2]
    skin.density = 0.0
    skin.rgba = [0.0, 0.0, 0.0, 0.0]
    skin.group = 3  # not drawn
    skin.friction = list(OBJECT_FRICTION)
    skin.contype, skin.conaffinity = CUP_SKIN_CONTYPE, CUP_SKIN_CONAFFINITY
    skin.condim = 3


def add_mug(spec: mujoco.MjSpec) -> None:
    """Mug with a box handle on its +y side."""
    mug = _GeomAdder(_free_body(spec, "mug"), RGBA["mug"])
    _add_container_walls(mug, MUG, segments=14)
    handle_y = MUG.outer_radius + 0.015
    mug.add(mujoco.mjtGeom.mjGEOM_BOX, (0.006, 0.004, 0.03), (0.0, handle_y + 0.011, 0.05))
    for z in (0.025, 0.075):
        mug.add(mujoco.mjtGeom.mjGEOM_BOX, (0.006, 0.0135, 0.004), (0.0, MUG.outer_radius + 0.0125, z))
    mug.set_total_mass(MUG_MASS_KG)


def add_tray(spec: mujoco.MjSpec) -> None:
    tray = _GeomAdder(_free_body(spec, "tray"), RGBA["tray"])
    lx, ly, lz = (s / 2 for s in TRAY_SIZE_M)
    tray.add(mujoco.mjtGeom.mjGEOM_BOX, (lx, ly, lz), (0.0, 0.0, lz))
    tray.set_total_mass(TRAY_MASS_KG)


def add_marbles(spec: mujoco.MjSpec) -> None:
    """Marbles: frictionless spheres free to move in x, y and z (three slide joints, qpos = centre).

    A frictionless sphere cannot be made to spin: every contact force acts along a normal through
    its centre and gravity acts at the centre. Its three rotational degrees of freedom would stay
    at rest forever, so they are left out; that takes 24 of the 48 marble velocities out of every
    step's dynamics (the saving: docs/benchmarks.md, "Simulated world speed").
    """
    for i in range(NUM_MARBLES):
        body = spec.worldbody.add_body()
        body.name = marble_name(i)
        for axis, direction in zip("xyz", np.eye(3)):
            joint = body.add_joint()
            joint.name = marble_joint_name(i, axis)
            joint.type = mujoco.mjtJoint.mjJNT_SLIDE
            joint.axis = list(direction)
        adder = _GeomAdder(body, RGBA["marble"], MARBLE_CONTYPE, MARBLE_CONAFFINITY)
        geom = adder.add(mujoco.mjtGeom.mjGEOM_SPHERE, (MARBLE_RADIUS_M,), (0.0, 0.0, 0.0))
        # Frictionless contacts (one constraint row instead of four): glass marbles roll almost
        # freely anyway, and the priority makes the marble's condim win over its partner's.
        geom.condim = 1
        geom.priority = 1
        adder.set_total_mass(MARBLE_MASS_KG)


def add_all_objects(spec: mujoco.MjSpec) -> None:
    """Add every task object and the marbles to `spec` (bodies named as in `TRACKED_OBJECTS`)."""
    add_banana(spec)
    add_basket(spec)
    add_bowl_and_pedestal(spec)
    add_cup(spec)
    add_mug(spec)
    add_tray(spec)
    add_marbles(spec)
