# Exercised by tests/test_sim_robot.py, tests/test_control_endeff.py
"""The contract every robot backend keeps: `Observation`, `Command` and the `Robot` protocol.

Frames and units: everything is in the robot's *base* frame (x forward across the table, y to the
robot's left, z up; origin at the base of link 0), in metres, radians and seconds. Quaternions are
unit quaternions in MuJoCo's (w, x, y, z) order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Protocol, runtime_checkable

import numpy as np

# The gripper command values are part of the robot contract; `world.arm` holds them for the scene too.
from lilac_robot.world.arm import GRIPPER_CLOSED as GRIPPER_CLOSED
from lilac_robot.world.arm import GRIPPER_OPEN as GRIPPER_OPEN

ARM_DOF = 7
TWIST_DIM = 6


@dataclass(frozen=True)
class Observation:
    """What a backend reports about the robot and the scene at one instant.

    Attributes:
        time_s: backend clock (simulated seconds for simulation, wall seconds for hardware).
        joint_positions: (7,) arm joint angles, rad.
        joint_velocities: (7,) arm joint rates, rad/s.
        ee_position_base: (3,) tool-centre-point position (between the fingertips), m.
        ee_quat_base: (4,) tool-centre-point orientation, unit quaternion (w, x, y, z).
        gripper_width: distance between the two fingers, m (0 closed .. 0.08 fully open).
        object_positions_base: object name -> (3,) position, m; empty when the backend cannot know.
        object_quats_base: object name -> (4,) orientation (w, x, y, z); empty when unknown.
        reference_joint_positions: (7,) joint angles the servos are driving the arm to, rad (the
            simulation's IK reference, the Franka's desired q_d); None when the backend has none.
            Contact can hold the arm back from it, so `SafetyFilter` bounds it as well.
    """

    time_s: float
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    ee_position_base: np.ndarray
    ee_quat_base: np.ndarray
    gripper_width: float
    object_positions_base: Mapping[str, np.ndarray] = field(default_factory=dict)
    object_quats_base: Mapping[str, np.ndarray] = field(default_factory=dict)
    reference_joint_positions: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """What a controller asks of the robot for one control period.

    Attributes:
        twist_base: (6,) end-effector twist, m/s and rad/s, base frame.
        gripper: 0 open, 1 closed.
        joint_velocities: (7,) rad/s, set by a controller of a joint-space control space (a
            joint-delta run, LILA's action space): the robot is then sent these
            (`SafetyFilter.command_joint_velocity`) and `twist_base` is their twist view
            J(q) q_dot at the current joints, for displays and logs. None: the twist is sent.
    """

    twist_base: np.ndarray
    gripper: float
    joint_velocities: np.ndarray | None = None


@runtime_checkable
class Robot(Protocol):
    """A robot arm with a two-finger gripper driven by end-effector twists.

    `command(twist_base, gripper)` asks for the 6-D tool twist (vx, vy, vz in m/s; wx, wy, wz in
    rad/s, base frame) to be held until the next command, and the gripper to be open (0) or
    closed (1). A backend with `realtime = False` (simulation) advances its own clock by one
    control period, 1 / control_rate_hz seconds, inside `command`; a backend with `realtime =
    True` (hardware) returns at once and the caller paces the loop in wall time.

    Callers never talk to a backend directly: every command passes through `SafetyFilter`.
    """

    control_rate_hz: float
    realtime: bool

    def reset(self, seed: int | None = None) -> Observation:
        """Return to the start configuration (for simulation: the scene `seed` determines)."""
        ...

    def observe(self) -> Observation:
        """Report the current state without moving."""
        ...

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        """Hold `twist_base` (6,) until the next command; set the gripper open (0) / closed (1)."""
        ...

    def close(self) -> None:
        """Stop the robot and release the backend's resources; safe to call twice."""
        ...


@runtime_checkable
class JointVelocityRobot(Robot, Protocol):
    """A `Robot` that also takes joint velocities (LILA's action space).

    `command_joint_velocity(joint_velocities, gripper)` asks for the 7 joint rates (rad/s) to be
    held until the next command, with the gripper open (0) or closed (1); timing as `command`.
    Like twists, they reach a backend only through `SafetyFilter.command_joint_velocity`.
    """

    def command_joint_velocity(self, joint_velocities: np.ndarray, gripper: float) -> None:
        """Hold `joint_velocities` (7,) rad/s until the next command; set the gripper open (0) / closed (1)."""
        ...
