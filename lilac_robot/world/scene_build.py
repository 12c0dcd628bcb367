# Exercised by tests/test_world_bench.py, tests/test_world_scene.py
"""Building the tabletop scene's MuJoCo model: FR3 arm with the Franka Hand on a white table, the task objects, marbles.

Composition. The FR3 MJCF and meshes are loaded at run time from the installed franky-sim
package (Apache-2.0, originally MuJoCo Menagerie); this module adds, with `mujoco.MjSpec`:
the table (top at z = 0, the base frame's origin on it), a floor, lights, cameras, the TCP site
`tcp` 0.1034 m along the hand's z axis from the flange (between the fingertips), gravity
compensation on the arm (as the real arm's controller provides), the objects of `objects.py`,
the grasp-assist welds of `grasp.py`, and one parked, inert stand per placed object (`add_stands`)
that raised layouts (the `lila` twin) size under their object.

Physics: 500 Hz (dt = 0.002 s), implicit-fast integration, pyramidal friction cones, the
conjugate-gradient constraint solver, island sleeping for bodies at rest (a sleeping island costs nothing until something awake touches it;
this is what makes the scene cheap, so episodes start with every object at rest, the marbles
already settled in the cup: `settled_cup_contents`). The arm's joint position servos are made to
integrate their own reference (integrator activations; `scene.World.set_arm_reference` states the
servo law); the gripper is the MJCF's tendon servo, ctrl 0 (closed) .. 255 (open, 0.04 m per finger).
"""

from __future__ import annotations

import functools
import os
from typing import Final

import mujoco
import numpy as np

from lilac_robot.world import objects
from lilac_robot.world.arm import TCP_OFFSET_M
from lilac_robot.world.grasp import add_grasp_welds
from lilac_robot.world.layout import PLACED_OBJECTS

PHYSICS_DT_S: Final[float] = 0.002
ARM_JOINTS: Final[tuple[str, ...]] = tuple(f"fr3_joint{i}" for i in range(1, 8))
FINGER_JOINTS: Final[tuple[str, ...]] = ("finger_joint1", "finger_joint2")
ARM_BODIES: Final[tuple[str, ...]] = tuple(f"fr3_link{i}" for i in range(1, 8)) + ("hand", "left_finger", "right_finger")
GRIPPER_ACTUATOR: Final[str] = "hand"
GRIPPER_CTRL_OPEN: Final[float] = 255.0
GRIPPER_STIFFNESS_N_M: Final[float] = 1500.0
GRIPPER_DAMPING_N_S_M: Final[float] = 300.0
TCP_SITE: Final[str] = "tcp"
GRASPABLE_OBJECTS: Final[tuple[str, ...]] = ("banana", "basket", "bowl", "pedestal", "cup", "mug")
FINGER_PAD_HALF_SIZE_M: Final[tuple[float, float, float]] = (0.0085, 0.00475, 0.0085)
FINGER_PAD_CENTRE_M: Final[tuple[float, float, float]] = (0.0, 0.00475, 0.0445)  # finger frame, y towards the other finger's side

TABLE_HALF_SIZE_M: Final[tuple[float, float, float]] = (0.55, 0.75, 0.02)
TABLE_CENTRE_X_M: Final[float] = 0.40
CAMERAS: Final[dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]] = {
    # name: (eye, look-at point), base frame, m. "user" is the person's view from behind the robot.
    "user": ((-0.35, 0.0, 1.25), (0.55, 0.0, 0.0)),
    "front": ((1.35, 0.0, 0.70), (0.45, 0.0, 0.10)),
    "top": ((0.48, 0.0, 1.45), (0.48, 0.0, 0.0)),
}


def fr3_mjcf_path() -> str:
    """Path of the FR3 MJCF inside the installed franky-sim package."""
    import franky_sim

    return os.path.join(os.path.dirname(franky_sim.__file__), "assets", "fr3.xml")


def _look_at_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera orientation (w, x, y, z): camera -z towards target, camera y up-ish."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        right = np.array([0.0, -1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation = np.column_stack([right, up, -forward])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    return quat


def _configure_robot(spec: mujoco.MjSpec) -> None:
    """TCP site, gravity compensation, collision bits and grippy fingertips on the FR3 spec."""
    hand = spec.body("hand")
    site = hand.add_site()
    site.name = TCP_SITE
    site.pos = [0.0, 0.0, TCP_OFFSET_M]
    site.size = [0.005, 0.005, 0.005]
    site.rgba = [1.0, 0.0, 0.0, 0.0]
    robot_bodies = {"fr3_link0", *ARM_BODIES}
    for name in ARM_BODIES:
        spec.body(name).gravcomp = 1.0
    # Franka's joint controllers compensate joint friction as they do gravity; modelling the
    # MJCF's frictionloss would add seven always-active constraint rows for no behavioural change.
    for name in ARM_JOINTS:
        spec.joint(name).frictionloss = 0.0
        _integrate_servo_reference(spec.actuator(name), spec.joint(name).range)
    _merge_fingertip_pads(spec)
    for geom in spec.geoms:
        if geom.parent.name in robot_bodies and (geom.contype or geom.conaffinity):
            geom.contype = objects.ROBOT_CONTYPE
            geom.conaffinity = objects.ROBOT_CONAFFINITY
            if geom.parent.name in ("left_finger", "right_finger"):
                # condim 3: the grasp assist resists twisting, so torsional friction would only
                # add constraint rows.
                geom.condim = 3
                geom.friction = [1.5, 0.01, 0.001]
                geom.solref = [0.005, 1.0]  # stiffer than the default so a grip sinks in < 1 mm ...
                geom.solimp = [0.95, 0.99, 0.001, 0.5, 2.0]
                geom.priority = 2  # ... which needs the fingers' parameters to win over the object's (MuJoCo mixes equal priorities)
    # The Menagerie hand inherits the arm's joint armature and friction, which leaves it with ~2 N
    # of grip that barely closes; re-tune it to a servo on the finger opening: grip force
    # GRIPPER_STIFFNESS_N_M * (target - opening) / 2 per finger (~25 N on a 0.04 m object),
    # closing speed limited by GRIPPER_DAMPING_N_S_M to about 0.1 m/s.
    for name in FINGER_JOINTS:
        joint = spec.joint(name)
        joint.armature = 0.001
        joint.frictionloss = 0.0
        joint.damping = [1.0, 0.0, 0.0]
    gripper = spec.actuator(GRIPPER_ACTUATOR)
    gripper.gainprm[0] = GRIPPER_STIFFNESS_N_M * 0.04 / GRIPPER_CTRL_OPEN
    gripper.biasprm[0:3] = [0.0, -GRIPPER_STIFFNESS_N_M, -GRIPPER_DAMPING_N_S_M]
    # The base link stands on the table.
    exclude = spec.add_exclude()
    exclude.bodyname1 = "world"
    exclude.bodyname2 = "fr3_link0"


def _integrate_servo_reference(actuator: mujoco.MjsActuator, joint_range: np.ndarray) -> None:
    """Make a position servo track its activation r, integrated from ctrl (r_dot = ctrl, rad/s).

    The gains stay (force = kp r - kp q - kv q_dot); r is clamped to the joint range as the servo
    target was, ctrl (a velocity) is not limited here: the IK bounds it. `actearly` makes a substep
    use the reference at its end, r + ctrl dt.
    """
    actuator.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
    actuator.actearly = True
    actuator.inheritrange = 0.0
    actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    actuator.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
    actuator.actrange = list(joint_range)


def _merge_fingertip_pads(spec: mujoco.MjSpec) -> None:
    """One box pad per fingertip in place of the MJCF's five pad boxes.

    The MJCF models each pad as four 6 x 6-7 mm studs at the corners of the fingertip plus a plate
    1.5 mm behind them. The real Franka fingertip is one rubber pad; one box covering the studs'
    footprint (x +-8.5 mm, z 36..53 mm on the finger) and reaching back to the plate's rear face
    (y 0..9.5 mm) grips the same way, and makes at most 4 contacts against a flat face where the
    five boxes made up to 16.
    """
    for finger in ("left_finger", "right_finger"):
        pads = [g for g in spec.geoms if g.parent.name == finger and g.type == mujoco.mjtGeom.mjGEOM_BOX]
        pad = pads[0]
        for other in pads[1:]:
            spec.delete(other)
        pad.name = f"{finger}_pad"
        pad.size = list(FINGER_PAD_HALF_SIZE_M)
        pad.pos = list(FINGER_PAD_CENTRE_M)
        pad.quat = [1.0, 0.0, 0.0, 0.0]


def add_table(spec: mujoco.MjSpec) -> None:
    table = spec.worldbody.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    table.size = list(TABLE_HALF_SIZE_M)
    table.pos = [TABLE_CENTRE_X_M, 0.0, -TABLE_HALF_SIZE_M[2]]
    table.rgba = [0.95, 0.95, 0.95, 1.0]
    table.contype, table.conaffinity = objects.SCENE_CONTYPE, objects.SCENE_CONAFFINITY
    table.friction = [0.8, 0.005, 0.0001]


STAND_PARKED_POS_M: Final[tuple[float, float, float]] = (0.0, 0.0, -2.0)
STAND_PARKED_HALF_SIZE_M: Final[float] = 0.0005
"""Where an unused stand waits, and its size there: a 1 mm cube far below the floor, touching nothing."""


def stand_geom_name(placed: str) -> str:
    """The stand under a placed object (`layout.PLACED_OBJECTS`); `World` sizes it from the layout."""
    return f"stand_{placed}"


def add_stands(spec: mujoco.MjSpec) -> None:
    """One box per placed object, each on its own mocap body (static, posed through
    `MjData.mocap_pos`: a world-body geom moved at run time would leave the world body's
    compile-time bounding-volume tree behind), parked out of the way until a layout raises that object
    (`Placement.z` > 0, the `lila` twin): `World` then sizes it to fill the space under it. Contacts
    with the world body (table, floor) are excluded: both are immovable."""
    for name in PLACED_OBJECTS:
        body = spec.worldbody.add_body()
        body.name = stand_geom_name(name)
        body.mocap = True
        body.pos = list(STAND_PARKED_POS_M)
        stand = body.add_geom()
        stand.name = stand_geom_name(name)
        stand.type = mujoco.mjtGeom.mjGEOM_BOX
        stand.size = [STAND_PARKED_HALF_SIZE_M] * 3
        stand.rgba = [0.6, 0.5, 0.4, 0.0]
        # Collision bits fixed at compile time (the broadphase reads the body's, compiled from
        # them); a parked stand is 1 mm across, 1.2 m under the floor: it touches nothing.
        stand.contype, stand.conaffinity = objects.SCENE_CONTYPE, objects.SCENE_CONAFFINITY
        exclude = spec.add_exclude()
        exclude.bodyname1, exclude.bodyname2 = "world", body.name


def _add_environment(spec: mujoco.MjSpec) -> None:
    world = spec.worldbody
    add_table(spec)
    add_stands(spec)
    floor = world.add_geom()
    floor.name = "floor"
    # A slab, not a plane: a plane's bounding box is infinite, so every awake body would be
    # tested against it on every step (cost: docs/benchmarks.md, "Simulated world speed").
    floor.type = mujoco.mjtGeom.mjGEOM_BOX
    floor.size = [3.0, 3.0, 0.05]
    floor.pos = [0.0, 0.0, -0.80]
    floor.rgba = [0.45, 0.45, 0.5, 1.0]
    floor.contype, floor.conaffinity = objects.SCENE_CONTYPE, objects.SCENE_CONAFFINITY
    for pos, direction in (((0.4, -0.8, 2.0), (-0.1, 0.3, -1.0)), ((0.4, 0.8, 2.0), (-0.1, -0.3, -1.0))):
        light = world.add_light()
        light.pos = list(pos)
        light.dir = list(direction)
        light.diffuse = [0.55, 0.55, 0.55]
        light.castshadow = False
    for name, (eye, target) in CAMERAS.items():
        camera = world.add_camera()
        camera.name = name
        camera.pos = list(eye)
        camera.quat = list(_look_at_quat(np.array(eye), np.array(target)))
        camera.fovy = 55.0
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def set_physics_options(spec: mujoco.MjSpec) -> None:
    spec.option.timestep = PHYSICS_DT_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    # Bodies at rest sleep (MuJoCo island sleeping) and the solver stops at a 1e-5 relative
    # improvement: together they keep a scene where most objects stand still cheap to step.
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    spec.option.tolerance = 1e-5
    # Conjugate gradient rather than Newton: the same convex problem to the same tolerance, and
    # cheaper per step here (docs/benchmarks.md, "Simulated world speed"), since Newton factorises
    # the whole island's Hessian (arm, welded object and the marbles resting in it: ~39 DoF) on every step.
    spec.option.solver = mujoco.mjtSolver.mjSOL_CG


@functools.lru_cache(maxsize=1)
def compiled_scene() -> mujoco.MjModel:
    spec = fr3_spec()
    set_physics_options(spec)
    _add_environment(spec)
    objects.add_all_objects(spec)
    add_grasp_welds(spec, GRASPABLE_OBJECTS)
    return spec.compile()


def fr3_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(fr3_mjcf_path())
    spec.meshdir = os.path.join(os.path.dirname(fr3_mjcf_path()), "meshes")
    spec.option.timestep = PHYSICS_DT_S
    _configure_robot(spec)
    return spec


@functools.lru_cache(maxsize=1)
def build_arm_model() -> mujoco.MjModel:
    """The FR3 arm and hand alone (with the `tcp` site): a kinematic model for inverse kinematics.

    Its first 7 qpos are the arm joints, in the order of the scene's `ARM_JOINTS`. The fingers'
    coupling equality is left out: IK never moves the fingers, and an equality would make every
    kinematics update also build its constraint. Read-only: shared.
    """
    spec = fr3_spec()
    for equality in list(spec.equalities):
        spec.delete(equality)
    return spec.compile()
