# Exercised by tests/test_sim_robot.py, tests/test_expert.py
"""`SimRobot`: the `Robot` protocol on the in-process MuJoCo scene, twists -> joints by mink IK.

One `command(twist_base, gripper)` (or `command_joint_velocity(q_dot, gripper)`, which moves the
servo reference at q_dot directly, no IK) advances one control period T = 1 / control_rate_hz of physics
(T / 0.002 s substeps; the rate must divide 500 Hz, e.g. 10, 20, 25, 50 or 100 Hz).

Differential IK: `robot/twist_ik.py` (`TwistIK`) turns the held twist into the servo reference's
joint velocities each period. Within the period q_ref moves linearly at qdot
(the servos integrate their reference every substep, one `World.step` call per period) and the
joint servos track it with velocity feed-forward (see `world/scene.py`). If contact holds the arm back by more than
`RESYNC_ERROR_RAD` on any joint, q_ref restarts from the measured configuration, so a blocked
arm never winds up.

Units: m, rad, s; twists (vx, vy, vz, wx, wy, wz) in m/s and rad/s, base frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.base import ARM_DOF, TWIST_DIM, Observation
from lilac_robot.robot.twist_ik import TwistIK
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.scene import World
from lilac_robot.world.scene_build import PHYSICS_DT_S

if TYPE_CHECKING:
    from lilac_robot.world.tasks import Task

MAX_CONTROL_RATE_HZ: Final[float] = 100.0
RESYNC_ERROR_RAD: Final[float] = 0.05


def substeps_per_period(control_rate_hz: float) -> int:
    """Physics substeps in one control period; raises `UserInputError` unless the rate divides 500 Hz."""
    physics_rate = 1.0 / PHYSICS_DT_S
    if not (0 < control_rate_hz <= MAX_CONTROL_RATE_HZ):
        raise UserInputError(f"control rate must be in (0, {MAX_CONTROL_RATE_HZ:g}] Hz, got {control_rate_hz:g}")
    n = round(physics_rate / control_rate_hz)
    if abs(n * control_rate_hz - physics_rate) > 1e-6:
        raise UserInputError(
            f"control rate {control_rate_hz:g} Hz does not divide the {physics_rate:g} Hz physics rate; use e.g. 10, 20, 25, 50 or 100"
        )
    return n


def validate_twist(twist_base: np.ndarray) -> np.ndarray:
    """The twist as a finite float array of shape (6,), or `UserInputError`."""
    twist = np.asarray(twist_base, dtype=float)
    if twist.shape != (TWIST_DIM,):
        raise UserInputError(f"a twist must have shape (6,) = (vx, vy, vz, wx, wy, wz), got shape {twist.shape}")
    if not np.all(np.isfinite(twist)):
        raise UserInputError("a twist must be finite; got NaN or infinity")
    return twist


def _validate_gripper(gripper: float) -> None:
    if not np.isfinite(gripper) or not 0.0 <= gripper <= 1.0:
        raise UserInputError(f"gripper must be a number in [0, 1] (0 open, 1 closed), got {gripper!r}")


class SimRobot:
    """`Robot` backend on a `World`; `realtime = False` (each command advances simulated time).

    Args:
        world: the scene to drive (a fresh `World()` if None).
        control_rate_hz: commands per simulated second; must divide 500 Hz, at most 100 Hz.
        task: optional task id; its `Task` is reset with the robot and evaluated after every
            command (`task_status`).
    """

    realtime = False

    def __init__(self, world: World | None = None, control_rate_hz: float = 10.0, task: str | None = None):
        if task is not None and task not in TASK_IDS:
            raise UserInputError(f"unknown task id {task!r}; choose one of: {', '.join(TASK_IDS)}")
        self.control_rate_hz = float(control_rate_hz)
        self.substeps = substeps_per_period(self.control_rate_hz)
        self.world = world if world is not None else World()
        self.ik = TwistIK(self.substeps * PHYSICS_DT_S)
        self.task_id = task
        self._task: Task | None = None
        self._q_ref = self.world.arm_joint_positions()
        self._gripper = 0.0
        model = self.world.model
        # qpos of every tracked object's free joint, (N, 7) = position (3) + quaternion (4), gathered in one read.
        starts = [model.joint(f"{name}_free").qposadr[0] for name in TRACKED_OBJECTS]
        self._object_qpos_index = np.array(starts)[:, None] + np.arange(7)
        self._init_task()

    def _init_task(self) -> None:
        if self.task_id is None:
            return
        from lilac_robot.world.tasks import make_task

        task = make_task(self.task_id)
        task.reset(self.world)
        self._task = task

    @property
    def task(self):
        """The `Task` evaluated after each command, or None."""
        return self._task

    @property
    def task_status(self):
        """The latest `TaskStatus` of `task`, or None without a task."""
        return None if self._task is None else self._task.status

    def reset(self, seed: int | None = None) -> Observation:
        """Home pose, gripper open, scene laid out by `seed` (the current layout's seed if None) under
        the current layout's condition (`lila`: this robot's task's twin arrangement)."""
        if seed is not None and seed < 0:
            raise UserInputError(f"seed must be a non-negative integer, got {seed}")
        layout = self.world.layout
        self.world.reset(layout.seed if seed is None else seed, layout.condition, self.task_id or layout.task)
        self._q_ref = self.world.arm_joint_positions()
        self.ik.forget_residual()
        self._gripper = 0.0
        if self._task is not None:
            self._task.reset(self.world)
        return self.observe()

    def observe(self) -> Observation:
        world = self.world
        position, quat = world.tcp_pose()
        poses = world.data.qpos[self._object_qpos_index]  # a copy: the observation does not alias the simulation
        return Observation(
            time_s=world.time_s,
            joint_positions=world.arm_joint_positions(),
            joint_velocities=world.arm_joint_velocities(),
            ee_position_base=position,
            ee_quat_base=quat,
            gripper_width=world.gripper_width(),
            object_positions_base=dict(zip(TRACKED_OBJECTS, poses[:, :3])),
            object_quats_base=dict(zip(TRACKED_OBJECTS, poses[:, 3:])),
            reference_joint_positions=self._q_ref.copy(),
        )

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        """Hold `twist_base` for one control period with the gripper open (0) or closed (1)."""
        twist = validate_twist(twist_base)
        _validate_gripper(gripper)
        self._resync_if_held_back()
        self._advance(self.ik.joint_velocities(self._q_ref, twist), gripper)

    def command_joint_velocity(self, joint_velocities: np.ndarray, gripper: float) -> None:
        """Hold joint velocities (7,) rad/s for one control period: the servo reference moves on at
        them (LILA's action space), the gripper open (0) or closed (1)."""
        q_dot = np.asarray(joint_velocities, dtype=float)
        if q_dot.shape != (ARM_DOF,) or not np.all(np.isfinite(q_dot)):
            raise UserInputError(f"joint velocities must be {ARM_DOF} finite numbers (rad/s), got {joint_velocities!r}")
        _validate_gripper(gripper)
        self._resync_if_held_back()
        self.ik.forget_residual()  # the IK's carried tracking residual means nothing once the reference moves without it
        self._advance(q_dot, gripper)

    def _resync_if_held_back(self) -> None:
        """Restart the reference from the measured joints when contact holds the arm back (module docstring)."""
        if np.max(np.abs(self.world.arm_joint_positions() - self._q_ref)) > RESYNC_ERROR_RAD:
            self._q_ref = self.world.arm_joint_positions()
            self.ik.forget_residual()

    def _advance(self, q_dot: np.ndarray, gripper: float) -> None:
        """One control period with the reference moving at `q_dot` rad/s and the gripper at `gripper`."""
        world = self.world
        self._gripper = float(gripper)
        world.set_gripper(self._gripper)
        world.set_arm_reference(self._q_ref, q_dot)
        world.step(self.substeps)
        self._q_ref = self._q_ref + self.ik.period_s * q_dot
        if self._task is not None:
            self._task.evaluate(world)

    def close(self) -> None:
        """Nothing to release in simulation; the arm holds its reference. Safe to call twice."""
        self._q_ref = self.world.arm_joint_positions()
        self.ik.forget_residual()
