"""`World`: the whole simulated scene of one episode -- reset from a seed, physics steps with the
grasp assist, the arm's servo reference, state snapshots and the poses and contacts tasks read.

The model comes from `model_pool.build_model` (the scene `scene_build.py` composes; the marbles
start settled, `marbles.settled_cup_contents`). The arm has the MJCF's joint position
servos (torque = kp (r - q) - kv q_dot), made to integrate their own reference: each arm
actuator's activation r (rad) moves at r_dot = ctrl (MuJoCo integrator dynamics, clamped to the
joint range). `set_arm_reference(q_ref, q_dot_ref)` sets r = q_ref + (kv / kp) q_dot_ref and
ctrl = q_dot_ref, which turns the servo into kp (q_ref(t) - q) + kv (q_dot_ref - q_dot) with
q_ref(t) moving on at q_dot_ref every substep: the arm tracks a moving reference without velocity
lag, and a whole control period is one `mj_step` call. The gripper is the MJCF's tendon servo,
ctrl 0 (closed) .. 255 (open, 0.04 m per finger).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lilac_robot.world import objects, rotations
from lilac_robot.world.arm import HOME_JOINT_POSITIONS, gripper_closed
from lilac_robot.world.grasp import STATE_SIZE as GRASP_STATE_SIZE
from lilac_robot.world.grasp import GraspAssist
from lilac_robot.world.layout import PLACED_OBJECTS, Layout, sample_layout
from lilac_robot.world.marbles import settled_cup_contents
from lilac_robot.world.model_pool import build_model
from lilac_robot.world.scene_build import (
    ARM_BODIES,
    ARM_JOINTS,
    FINGER_JOINTS,
    GRASPABLE_OBJECTS,
    GRIPPER_ACTUATOR,
    GRIPPER_CTRL_OPEN,
    STAND_PARKED_HALF_SIZE_M,
    STAND_PARKED_POS_M,
    TCP_SITE,
    stand_geom_name,
)


class World:
    """The whole simulated scene; `seed` (and `condition`) determine where everything starts.

    Attributes:
        model, data: MuJoCo model and data of the scene.
        layout: the sampled placements (see `layout.py`).
        grasp: the grasp assist (see `grasp.py`).
    """

    def __init__(self, seed: int = 0, condition: str = "nominal", task: str | None = None):
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        self.grasp = GraspAssist(self.model, GRASPABLE_OBJECTS)
        self._arm_qpos = np.array([self.model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._arm_dof = np.array([self.model.joint(j).dofadr[0] for j in ARM_JOINTS])
        self._finger_qpos = np.array([self.model.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._arm_actuators = np.array([self.model.actuator(j).id for j in ARM_JOINTS])
        self._arm_references = self.model.actuator_actadr[self._arm_actuators]
        self._gripper_actuator = self.model.actuator(GRIPPER_ACTUATOR).id
        self._gripper_ctrl_per_m = float(
            -self.model.actuator_biasprm[self._gripper_actuator, 1] / self.model.actuator_gainprm[self._gripper_actuator, 0]
        )
        self._gripper_command = 0.0
        kp = self.model.actuator_gainprm[self._arm_actuators, 0]
        kv = -self.model.actuator_biasprm[self._arm_actuators, 2]
        self._velocity_feedforward_s = kv / kp
        self._tcp_site = self.model.site(TCP_SITE).id
        self._free_qpos = {name: self.model.joint(f"{name}_free").qposadr[0] for name in objects.TRACKED_OBJECTS}
        tracked_qpos = [self._free_qpos[name] for name in objects.TRACKED_OBJECTS]
        self._tracked_position_index = np.array(tracked_qpos)[:, None] + np.arange(3)
        self._free_dof = {name: self.model.jnt_dofadr[self.model.joint(f"{name}_free").id] for name in self._free_qpos}
        # Each marble's x, y, z slide joints are consecutive: qpos (and qvel) adr .. adr + 2.
        marble_x = [self.model.joint(objects.marble_joint_name(i, "x")) for i in range(objects.NUM_MARBLES)]
        self._marble_position_index = np.array([joint.qposadr[0] for joint in marble_x])[:, None] + np.arange(3)
        self._marble_velocity_index = np.array([joint.dofadr[0] for joint in marble_x])[:, None] + np.arange(3)
        # Per body: is it the arm or hand (fingers excluded), is it any part of the robot.
        self._is_arm_body = np.zeros(self.model.nbody, dtype=bool)
        self._is_arm_body[[self.model.body(n).id for n in ARM_BODIES if not n.endswith("finger")]] = True
        self._is_robot_body = np.zeros(self.model.nbody, dtype=bool)
        self._is_robot_body[[self.model.body(n).id for n in ("fr3_link0", *ARM_BODIES)]] = True
        self._is_arm_geom = self._is_arm_body[self.model.geom_bodyid]
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._stand_geoms = np.array([self.model.geom(stand_geom_name(name)).id for name in PLACED_OBJECTS])
        stand_bodies = [self.model.body(stand_geom_name(name)).id for name in PLACED_OBJECTS]
        self._stand_mocaps = self.model.body_mocapid[stand_bodies]
        self._stand_bvh = dict(zip(PLACED_OBJECTS, self.model.body_bvhadr[stand_bodies].tolist()))  # one node: the stand's box
        self.layout: Layout = sample_layout(seed, condition, task)
        self.reset(seed, condition, task)

    # ---------------------------------------------------------------- episode control
    def reset(self, seed: int, condition: str = "nominal", task: str | None = None) -> None:
        """Arm at `HOME_JOINT_POSITIONS`, gripper open, objects where `seed` puts them, at rest
        (`task`: the task whose arrangement the `lila` condition lays out; see `layout.py`)."""
        self.reset_to_layout(sample_layout(seed, condition, task))

    def reset_to_layout(self, layout: Layout) -> None:
        """As `reset`, with the objects where `layout` puts them (e.g. `layout.twin_layout`)."""
        self.layout = layout
        mujoco.mj_resetData(self.model, self.data)
        self.grasp.release(self.data)
        self.data.qpos[self._arm_qpos] = HOME_JOINT_POSITIONS
        self.data.qpos[self._finger_qpos] = 0.04
        self._place_objects()
        self._place_stands()
        self.set_arm_reference(HOME_JOINT_POSITIONS, np.zeros(7))
        self.set_gripper(0.0)
        mujoco.mj_forward(self.model, self.data)

    def place_arm(self, joint_positions: np.ndarray) -> None:
        """Put the arm at rest at `joint_positions` (7,) rad, its servos holding them (a recording's
        first state: call after a reset, before the first step)."""
        self.data.qpos[self._arm_qpos] = joint_positions
        self.data.qvel[self._arm_dof] = 0.0
        self.set_arm_reference(np.asarray(joint_positions, dtype=float), np.zeros(7))
        mujoco.mj_forward(self.model, self.data)

    def _set_free_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        adr = self._free_qpos[name]
        self.data.qpos[adr : adr + 3] = pos
        self.data.qpos[adr + 3 : adr + 7] = quat

    def _place_objects(self) -> None:
        p = self.layout.placements
        for name in ("banana", "basket", "pedestal", "mug", "tray"):
            self._set_free_pose(name, np.array([p[name].x, p[name].y, p[name].z]), rotations.about_z(p[name].yaw))
        pedestal = p["pedestal"]
        self._set_free_pose("bowl", np.array([pedestal.x, pedestal.y, pedestal.z + objects.PEDESTAL_HEIGHT_M]), rotations.about_z(0.0))
        contents = settled_cup_contents()
        cup = np.array([p["cup"].x, p["cup"].y, p["cup"].z + contents.cup_z])
        self._set_free_pose("cup", cup, contents.cup_quat)
        self.data.qpos[self._marble_position_index] = cup + contents.marble_offsets

    def _place_stands(self) -> None:
        """Size each raised object's stand to fill the space under it (its footprint plus
        `objects.STAND_OVERHANG_M`, turned with it); park the others (`scene_build.add_stands`)."""
        model = self.model
        for name, geom, mocap in zip(PLACED_OBJECTS, self._stand_geoms.tolist(), self._stand_mocaps.tolist()):
            placement = self.layout.placements[name]
            raised = placement.z > 0.0
            if raised:
                half_x, half_y = objects.stand_half_extents_m(name)
                size = np.array([half_x, half_y, placement.z / 2])
                self.data.mocap_pos[mocap] = (placement.x, placement.y, placement.z / 2)
                self.data.mocap_quat[mocap] = rotations.about_z(placement.yaw)
            else:
                size = np.full(3, STAND_PARKED_HALF_SIZE_M)
                self.data.mocap_pos[mocap] = STAND_PARKED_POS_M
            model.geom_size[geom] = size
            model.geom_rbound[geom] = float(np.linalg.norm(size))
            model.geom_aabb[geom] = model.bvh_aabb[self._stand_bvh[name]] = np.concatenate(
                [np.zeros(3), size]
            )  # the broadphase reads the body's
            model.geom_rgba[geom, 3] = 1.0 if raised else 0.0

    def step(self, n_substeps: int = 1) -> None:
        """Advance physics by `n_substeps` x 0.002 s, applying the grasp-assist rules every substep.

        Only a closed gripper holding nothing can engage the weld, so only then are substeps taken
        one at a time; once it engages, the rest run in one `mj_step` call.
        """
        gripper_closed = self.gripper_command_closed
        remaining = n_substeps
        if not gripper_closed or self.grasp.held_index != -1:
            self.grasp.update(self.data, gripper_closed, self._gripper_opening_m())
        else:
            while remaining and self.grasp.held_index == -1:
                mujoco.mj_step(self.model, self.data)
                remaining -= 1
                self.grasp.update(self.data, gripper_closed, self._gripper_opening_m())
        self._apply_gripper_ctrl()
        if remaining:
            mujoco.mj_step(self.model, self.data, nstep=remaining)

    def set_pose(
        self,
        joint_positions: np.ndarray,
        gripper_width: float,
        object_poses: dict[str, tuple[np.ndarray, np.ndarray]],
        marble_positions: np.ndarray | None = None,
    ) -> None:
        """Pose the scene directly, without physics (for drawing recorded states): the arm's joints
        (rad), each finger at half `gripper_width` (m), tracked objects at (position m, quaternion
        (w, x, y, z)), marbles at their centres (NUM_MARBLES, 3) m; velocities zero; kinematics updated."""
        self.data.qvel[:] = 0.0
        self.data.qpos[self._arm_qpos] = joint_positions
        self.data.qpos[self._finger_qpos] = 0.5 * gripper_width
        for name, (position, quat) in object_poses.items():
            self._set_free_pose(name, np.asarray(position), np.asarray(quat))
        if marble_positions is not None:
            self.data.qpos[self._marble_position_index] = marble_positions
        mujoco.mj_forward(self.model, self.data)

    # ---------------------------------------------------------------- actuation
    def set_arm_reference(self, q_ref: np.ndarray, q_dot_ref: np.ndarray) -> None:
        """Servo the arm to joint positions `q_ref` (rad) now, moving on at `q_dot_ref` (rad/s).

        The reference keeps moving at `q_dot_ref` through every following substep until the next
        call (pass zeros to hold `q_ref`); it stops at the joint limits.
        """
        self.data.act[self._arm_references] = q_ref + self._velocity_feedforward_s * q_dot_ref
        self.data.ctrl[self._arm_actuators] = q_dot_ref

    def set_gripper(self, command: float) -> None:
        """Gripper command: 0 open .. 1 closed.

        While the grasp assist holds an object the servo holds the opening of the moment it
        engaged instead (see `grasp.py`), until the command opens the gripper.
        """
        self._gripper_command = min(max(float(command), 0.0), 1.0)
        self._apply_gripper_ctrl()

    def _apply_gripper_ctrl(self) -> None:
        """Servo target: the commanded opening, or the held grip's opening while welded.

        The servo's target opening (tendon length, m) is gain * ctrl / stiffness, so
        ctrl = opening * stiffness / gain.
        """
        if self.grasp.held_index != -1:
            ctrl = self.grasp.held_gripper_opening_m * self._gripper_ctrl_per_m
        else:
            ctrl = GRIPPER_CTRL_OPEN * (1.0 - self._gripper_command)
        self.data.ctrl[self._gripper_actuator] = ctrl

    def _gripper_opening_m(self) -> float:
        """The gripper servo's current opening (its tendon length), m."""
        return float(self.data.actuator_length[self._gripper_actuator])

    @property
    def gripper_command_closed(self) -> bool:
        return gripper_closed(self._gripper_command)

    # ---------------------------------------------------------------- state
    def get_state(self) -> np.ndarray:
        """Full physics state (mjSTATE_INTEGRATION) followed by the grasp-assist state."""
        size = mujoco.mj_stateSize(self.model, self._state_spec)
        physics = np.empty(size)
        mujoco.mj_getState(self.model, self.data, physics, self._state_spec)
        return np.concatenate([physics, self.grasp.get_state(self.data)])

    def set_state(self, state: np.ndarray) -> None:
        """Restore a `get_state` snapshot exactly."""
        size = mujoco.mj_stateSize(self.model, self._state_spec)
        if state.shape != (size + GRASP_STATE_SIZE,):
            raise ValueError(f"state must have shape ({size + GRASP_STATE_SIZE},), got {state.shape}")
        mujoco.mj_setState(self.model, self.data, state[:size], self._state_spec)
        self.grasp.set_state(self.data, state[size:])
        # The command is not part of MuJoCo's state: a held object means closed, else ctrl says it.
        opening_command = self.data.ctrl[self._gripper_actuator] / GRIPPER_CTRL_OPEN
        self._gripper_command = 1.0 if self.grasp.held_index != -1 else float(1.0 - opening_command)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def arm_joint_positions(self) -> np.ndarray:
        """(7,) arm joint angles, rad (a copy: indexing with an index array copies)."""
        return self.data.qpos[self._arm_qpos]

    def arm_joint_velocities(self) -> np.ndarray:
        """(7,) arm joint rates, rad/s (a copy)."""
        return self.data.qvel[self._arm_dof]

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) m and orientation (w, x, y, z), base frame."""
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp_site])
        return self.data.site_xpos[self._tcp_site].copy(), quat

    def gripper_width(self) -> float:
        """Distance between the fingers, m (sum of the two finger joint positions)."""
        left, right = self.data.qpos[self._finger_qpos].tolist()
        return left + right

    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) m and orientation (w, x, y, z) of a tracked object, base frame."""
        if name not in self._free_qpos:
            raise KeyError(f"unknown object {name!r}; tracked objects: {', '.join(objects.TRACKED_OBJECTS)}")
        adr = self._free_qpos[name]
        return self.data.qpos[adr : adr + 3].copy(), self.data.qpos[adr + 3 : adr + 7].copy()

    def object_quat(self, name: str) -> tuple[float, float, float, float]:
        """Orientation (w, x, y, z) of a tracked object, base frame, as floats."""
        adr = self._free_qpos[name]
        return tuple(self.data.qpos[adr + 3 : adr + 7].tolist())

    def object_linear_speed(self, name: str) -> float:
        """Speed of an object's body origin, m/s."""
        adr = self._free_dof[name]
        vx, vy, vz = self.data.qvel[adr : adr + 3]
        return math.sqrt(vx * vx + vy * vy + vz * vz)

    def tracked_object_positions(self) -> np.ndarray:
        """(len(TRACKED_OBJECTS), 3) body origins in `objects.TRACKED_OBJECTS` order, m, base frame (a copy)."""
        return self.data.qpos[self._tracked_position_index]

    def marble_positions(self) -> np.ndarray:
        """(NUM_MARBLES, 3) marble centres, m, base frame."""
        return self.data.qpos[self._marble_position_index]

    def place_marble(self, index: int, position: np.ndarray) -> None:
        """Put marble `index`'s centre at `position` (base frame, m), at rest; call `step` or `mj_forward` after."""
        self.data.qpos[self._marble_position_index[index]] = position
        self.data.qvel[self._marble_velocity_index[index]] = 0.0

    def marble_speeds(self) -> np.ndarray:
        """(NUM_MARBLES,) speeds of the marble centres, m/s."""
        return np.linalg.norm(self.data.qvel[self._marble_velocity_index], axis=1)

    def arm_contacts(self) -> list[tuple[str, str]]:
        """(robot body, other body) for each contact of the arm or hand (fingers excluded) with the scene."""
        if self.data.ncon == 0:
            return []
        geoms = self.data.contact.geom  # (ncon, 2)
        if not self._is_arm_geom[geoms].any():
            return []
        bodies = self.model.geom_bodyid[geoms]
        found: list[tuple[str, str]] = []
        for robot_side in (0, 1):
            robot_body, other = bodies[:, robot_side], bodies[:, 1 - robot_side]
            hits = self._is_arm_body[robot_body] & ~self._is_robot_body[other]
            found.extend((self.model.body(int(a)).name, self.model.body(int(b)).name) for a, b in zip(robot_body[hits], other[hits]))
        return found
