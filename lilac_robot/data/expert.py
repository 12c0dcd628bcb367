"""The scripted expert: a closed-loop waypoint controller on privileged object poses.

It issues the same `Command(twist_base, gripper)` a person would: approach, descend, grasp, lift,
transport, then place (pick tasks) or tilt, pour and tilt back (pour tasks), turning the gripper
where the task needs it (aligning the banana with the basket, the basket with the tray).

Every decision is re-derived from the current `Observation` (state-based phases with progress
checks), so an imperfectly driven robot still gets a sensible desired command:

* holding is inferred, not remembered: the fingers have stopped closing at the width the grasp
  expects and the grasp point is at the TCP;
* a finished placement is recognised from the object's pose (e.g. the banana inside the basket);
* the only memory is the previous gripper width (to see that closing has stopped), the pour
  dwell (control steps spent tilted past the pour angle) and whether the pour has been done.

Control law. Target TCP pose (p*, R*) per phase; twist v = clip(K_LIN (p* - p), V_MAX),
w = clip(K_ROT rotvec(R* R^T), W_MAX), base frame. Grasp orientations are "hand down, yawed by
psi": R* = Rz(psi) Rx(pi) (fingers close along Rz(psi) y). Pouring rolls the cup about base +x
(R* = Rx(theta) R_grasp): the arm's wrist reaches ~140 degrees that way, the mouth turns to -y.
Carried objects are steered by their own position: p* = p + (object target - object position).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy.spatial.transform import Rotation

from lilac_robot.control.base import Command
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.base import GRIPPER_CLOSED, GRIPPER_OPEN, Observation
from lilac_robot.world import objects

K_LIN: Final[float] = 2.5  # 1/s
K_ROT: Final[float] = 2.5  # 1/s
V_MAX: Final[float] = 0.20  # m/s, under the safety filter's 0.25
V_FINE: Final[float] = 0.08  # m/s near objects (descend, lower)
W_MAX: Final[float] = 0.8  # rad/s
W_POUR: Final[float] = 0.6  # rad/s while tilting the cup
HOVER_M: Final[float] = 0.10  # approach height above the grasp point
CARRY_BOTTOM_Z_M: Final[float] = 0.20  # carried objects' bottoms clear the bowl on its pedestal (0.16 m)
OPEN_WIDTH_M: Final[float] = 0.075
POUR_ANGLE_RAD: Final[float] = math.radians(135.0)
POUR_DWELL_S: Final[float] = 2.0
POUR_LIP_CLEARANCE_M: Final[float] = 0.05  # lowest lip point above the target's rim
DOWN: Final[Rotation] = Rotation.from_euler("x", math.pi)


def _rotation(quat_wxyz: np.ndarray) -> Rotation:
    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w])


def _yaw(quat_wxyz: np.ndarray) -> float:
    matrix = _rotation(quat_wxyz).as_matrix()
    return math.atan2(matrix[1, 0], matrix[0, 0])


def _wrap_half_turn(angle: float) -> float:
    """Angle modulo pi, in (-pi/2, pi/2]: grasps and aligned boxes are symmetric under a half turn."""
    return angle - math.pi * math.ceil((angle - math.pi / 2) / math.pi)


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


@dataclass(frozen=True)
class Grasp:
    """Where to grasp: TCP position (m), hand yaw psi (rad), expected finger opening when closed (m)."""

    point: np.ndarray
    yaw: float
    width: float


def _closed_on_nothing_below(grasp: Grasp) -> float:
    """A finger opening below this means the fingers closed past the object: a missed grasp."""
    return 0.6 * grasp.width - 0.002


def _grasp_yaw_near(tcp_yaw: float, finger_axis_yaw: float) -> float:
    """Hand yaw closing the fingers along the horizontal direction `finger_axis_yaw`, nearest `tcp_yaw`."""
    return tcp_yaw + _wrap_half_turn(finger_axis_yaw - math.pi / 2 - tcp_yaw)


def _hand_yaw(obs: Observation) -> float:
    """psi with R_tcp = Rz(psi) Rx(pi) (meaningful while the hand points down)."""
    return _yaw(obs.ee_quat_base)


def _grasp(task_id: str, obs: Observation) -> Grasp:
    carried = _CARRIED[task_id]
    position = np.asarray(obs.object_positions_base[carried], dtype=float)
    quat = np.asarray(obs.object_quats_base[carried], dtype=float)
    rotation = _rotation(quat)
    yaw = _yaw(quat)
    hand = _hand_yaw(obs)
    if carried == "banana":  # fingers across the middle segment
        point = position + rotation.apply([0.0, 0.0, objects.BANANA_RADIUS_M])
        return Grasp(point, _grasp_yaw_near(hand, yaw + math.pi / 2), 2 * objects.BANANA_RADIUS_M)
    if carried == "basket":  # the handle bar nearer the robot, fingers across the bar
        handle_x = objects.basket_handle_x()
        ends = [position + rotation.apply([sign * handle_x, 0.0, objects.BASKET_HANDLE_HEIGHT_M]) for sign in (-1.0, 1.0)]
        point = min(ends, key=lambda p: float(np.hypot(p[0], p[1])))
        return Grasp(point, _grasp_yaw_near(hand, yaw), 2 * objects.BASKET_HANDLE_RADIUS_M)
    if carried == "bowl":  # the rim on the bowl's -y side (towards the tray), fingers across the wall
        ring = objects.BOWL.outer_radius - objects.BOWL.wall / 2
        point = position + np.array([0.0, -ring, objects.BOWL.height - 0.012])
        return Grasp(point, _grasp_yaw_near(hand, math.pi / 2), objects.BOWL.wall)
    # cup: around its body near the top, fingers along base y
    point = position + rotation.apply([0.0, 0.0, objects.CUP.height - 0.02])
    return Grasp(point, _grasp_yaw_near(hand, math.pi / 2), 2 * objects.CUP.outer_radius)


_CARRIED: Final[dict[str, str]] = {
    "pick-banana": "banana",
    "pick-fruit-basket": "basket",
    "pick-cereal": "bowl",
    "pour-cereal": "cup",
    "pour-coffee": "cup",
}
_POUR_TARGET: Final[dict[str, tuple[str, objects.ContainerShape]]] = {
    "pour-cereal": ("bowl", objects.BOWL),
    "pour-coffee": ("mug", objects.MUG),
}


class ScriptedExpert:
    """Solves one task from privileged observations; `act` once per control step.

    Attributes:
        task_id: one of `intents.TASK_IDS`.
        phase: name of the phase the last `act` chose (see `PHASES`).
        done: True once the task's motion is complete (placed and retreated, or poured and upright).
    """

    PHASES: Final[tuple[str, ...]] = (
        "open-gripper", "approach", "descend", "close", "lift", "transport", "lower", "release",
        "retreat", "tilt", "pour", "untilt", "done",
    )

    def __init__(self, task_id: str, control_rate_hz: float = 10.0):
        if task_id not in TASK_IDS:
            raise ValueError(f"unknown task id {task_id!r}; valid: {', '.join(TASK_IDS)}")
        self.task_id = task_id
        self.control_rate_hz = control_rate_hz
        self.carried = _CARRIED[task_id]
        self.phase = "approach"
        self._previous_width = OPEN_WIDTH_M
        self._pour_steps = 0
        self._poured = False

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def reset(self, observation: Observation) -> None:
        self.phase = "approach"
        self._previous_width = observation.gripper_width
        self._pour_steps = 0
        self._poured = False

    # ------------------------------------------------------------------ decisions
    def act(self, observation: Observation) -> Command:
        """The command a skilled operator would send now."""
        obs = observation
        grasp = _grasp(self.task_id, obs)
        held = self._holding(obs, grasp)
        if self.task_id in _POUR_TARGET:
            command = self._pour_step(obs, grasp, held)
        else:
            command = self._place_step(obs, grasp, held)
        self._previous_width = obs.gripper_width
        return command

    def _holding(self, obs: Observation, grasp: Grasp) -> bool:
        settled = abs(obs.gripper_width - self._previous_width) < 0.001
        closed_on_it = _closed_on_nothing_below(grasp) < obs.gripper_width < grasp.width + 0.004
        at_tcp = np.linalg.norm(grasp.point - obs.ee_position_base) < 0.025
        return bool(settled and closed_on_it and at_tcp)

    def _reach_for(self, obs: Observation, grasp: Grasp) -> Command:
        """Not holding the object: open, approach from above, descend, close."""
        tcp = obs.ee_position_base
        yaw_error = abs(_wrap_half_turn(grasp.yaw - _hand_yaw(obs)))
        at_grasp = np.linalg.norm(grasp.point - tcp) < 0.006 and yaw_error < 0.08
        if at_grasp and obs.gripper_width > _closed_on_nothing_below(grasp):
            return self._go(obs, "close", grasp.point, self._down(grasp.yaw), GRIPPER_CLOSED, V_FINE)
        if obs.gripper_width < OPEN_WIDTH_M:
            return self._go(obs, "open-gripper", tcp, self._down(grasp.yaw), GRIPPER_OPEN)
        horizontal_error = float(np.hypot(*(grasp.point[:2] - tcp[:2])))
        hover = grasp.point + np.array([0.0, 0.0, HOVER_M])
        if horizontal_error < 0.01 and yaw_error < 0.08 and tcp[2] < hover[2] + 0.02:
            return self._go(obs, "descend", grasp.point, self._down(grasp.yaw), GRIPPER_OPEN, V_FINE)
        if horizontal_error > 0.03 and tcp[2] < hover[2] - 0.03:
            hover = np.array([tcp[0], tcp[1], hover[2]])  # rise before moving sideways
        return self._go(obs, "approach", hover, self._down(grasp.yaw), GRIPPER_OPEN)

    def _place_step(self, obs: Observation, grasp: Grasp, held: bool) -> Command:
        tcp = obs.ee_position_base
        if not held and self._placed(obs):
            above = np.array([tcp[0], tcp[1], grasp.point[2] + HOVER_M])
            if tcp[2] < above[2] - 0.01:
                return self._go(obs, "retreat", above, _rotation(obs.ee_quat_base), GRIPPER_OPEN, V_FINE)
            return self._hold(obs, "done", GRIPPER_OPEN)
        if not held:
            if self.phase == "release" and obs.gripper_width < OPEN_WIDTH_M:
                return self._hold(obs, "release", GRIPPER_OPEN)
            return self._reach_for(obs, grasp)
        target_position, target_yaw = self._place_target(obs)
        return self._carry(obs, grasp, target_position, target_yaw)

    def _carry(self, obs: Observation, grasp: Grasp, target: np.ndarray, target_yaw: float | None) -> Command:
        """Holding: lift, transport at carry height, lower onto `target` (object origin), release."""
        tcp = obs.ee_position_base
        position = np.asarray(obs.object_positions_base[self.carried])
        yaw_now = _yaw(obs.object_quats_base[self.carried])
        yaw_offset = 0.0 if target_yaw is None else _wrap_half_turn(target_yaw - yaw_now)
        hand_rotation = Rotation.from_euler("z", yaw_offset) * _rotation(obs.ee_quat_base)
        horizontal_error = float(np.hypot(*(target[:2] - position[:2])))
        if horizontal_error > 0.01 or abs(yaw_offset) > 0.06:
            if position[2] < CARRY_BOTTOM_Z_M - 0.02 and horizontal_error > 0.03:
                lift = tcp + np.array([0.0, 0.0, CARRY_BOTTOM_Z_M - position[2]])
                return self._go(obs, "lift", lift, hand_rotation, GRIPPER_CLOSED)
            goal = tcp + np.r_[target[:2] - position[:2], CARRY_BOTTOM_Z_M - position[2]]
            return self._go(obs, "transport", goal, hand_rotation, GRIPPER_CLOSED)
        if position[2] - target[2] > 0.005:
            return self._go(obs, "lower", tcp + (target - position), hand_rotation, GRIPPER_CLOSED, V_FINE)
        return self._hold(obs, "release", GRIPPER_OPEN)

    def _place_target(self, obs: Observation) -> tuple[np.ndarray, float | None]:
        """Where the carried object's origin goes, and the yaw it should have (None: any)."""
        if self.task_id == "pick-banana":
            basket = np.asarray(obs.object_positions_base["basket"])
            # Released 6 cm above the floor so the hand stays clear of the basket's walls.
            return basket + np.array([0.0, 0.0, objects.BASKET_WALL_M + 0.06]), _yaw(obs.object_quats_base["basket"])
        tray = np.asarray(obs.object_positions_base["tray"])
        top = tray + np.array([0.0, 0.0, objects.TRAY_SIZE_M[2]])
        if self.task_id == "pick-fruit-basket":
            return top + np.array([0.0, 0.0, 0.012]), _yaw(obs.object_quats_base["tray"])
        return top + np.array([0.0, 0.0, 0.008]), None

    def _placed(self, obs: Observation) -> bool:
        """The carried object is where the task wants it (judged from poses only)."""
        position = np.asarray(obs.object_positions_base[self.carried])
        if self.task_id == "pick-banana":
            host, half = "basket", (objects.BASKET_SIZE_M[0] / 2 - 0.02, objects.BASKET_SIZE_M[1] / 2 - 0.02)
            top = objects.BASKET_SIZE_M[2]
        else:
            host, half = "tray", (objects.TRAY_SIZE_M[0] / 2, objects.TRAY_SIZE_M[1] / 2)
            top = objects.TRAY_SIZE_M[2] + 0.03
        local = _rotation(obs.object_quats_base[host]).inv().apply(position - np.asarray(obs.object_positions_base[host]))
        return bool(abs(local[0]) < half[0] and abs(local[1]) < half[1] and local[2] < top)

    # ------------------------------------------------------------------ pouring
    def _pour_step(self, obs: Observation, grasp: Grasp, held: bool) -> Command:
        tcp = obs.ee_position_base
        cup_rotation = _rotation(obs.object_quats_base["cup"])
        tilt = math.acos(float(np.clip(cup_rotation.apply([0.0, 0.0, 1.0])[2], -1.0, 1.0)))
        if self._poured and tilt < math.radians(10.0):
            return self._hold(obs, "done", GRIPPER_CLOSED if held else GRIPPER_OPEN)
        if not held and tilt < math.radians(20.0):
            return self._reach_for(obs, grasp)
        if self._poured:
            axis = np.cross(cup_rotation.apply([0.0, 0.0, 1.0]), [0.0, 0.0, 1.0])
            to_upright = Rotation.from_rotvec(axis / max(float(np.linalg.norm(axis)), 1e-9) * tilt)
            upright = to_upright * _rotation(obs.ee_quat_base)
            return self._go(obs, "untilt", tcp, upright, GRIPPER_CLOSED, w_max=W_POUR)
        target_name, shape = _POUR_TARGET[self.task_id]
        target = np.asarray(obs.object_positions_base[target_name])
        rim_z = target[2] + shape.height
        lip = self._pour_lip(obs, cup_rotation)
        pour_point = np.array([target[0], target[1], rim_z + POUR_LIP_CLEARANCE_M])
        if tilt < math.radians(5.0):
            horizontal_error = float(np.hypot(*(pour_point[:2] - lip[:2])))
            cup_bottom = np.asarray(obs.object_positions_base["cup"])[2]
            if horizontal_error > 0.015 or abs(pour_point[2] - lip[2]) > 0.02:
                if cup_bottom < CARRY_BOTTOM_Z_M - 0.02 and horizontal_error > 0.03:
                    lift = tcp + np.array([0.0, 0.0, CARRY_BOTTOM_Z_M - cup_bottom])
                    return self._go(obs, "lift", lift, self._down(grasp.yaw), GRIPPER_CLOSED)
                return self._go(obs, "transport", tcp + (pour_point - lip), self._down(grasp.yaw), GRIPPER_CLOSED)
        keep_lip = tcp + (pour_point - lip)
        if tilt < POUR_ANGLE_RAD - math.radians(5.0) and self._pour_steps == 0:
            tilted = Rotation.from_euler("x", POUR_ANGLE_RAD - tilt) * _rotation(obs.ee_quat_base)
            return self._go(obs, "tilt", keep_lip, tilted, GRIPPER_CLOSED, w_max=W_POUR)
        self._pour_steps += 1
        if self._pour_steps >= POUR_DWELL_S * self.control_rate_hz:
            self._poured = True
        return self._go(obs, "pour", keep_lip, _rotation(obs.ee_quat_base), GRIPPER_CLOSED)

    @staticmethod
    def _pour_lip(obs: Observation, cup_rotation: Rotation) -> np.ndarray:
        """Lowest point of the cup's rim (where marbles leave), or the mouth centre when upright."""
        axis = cup_rotation.apply([0.0, 0.0, 1.0])
        mouth = np.asarray(obs.object_positions_base["cup"]) + axis * objects.CUP.height
        downhill = np.array([0.0, 0.0, -1.0]) + axis[2] * axis
        norm = float(np.linalg.norm(downhill))
        return mouth if norm < 1e-6 else mouth + objects.CUP.inner_radius * downhill / norm

    # ------------------------------------------------------------------ control law
    @staticmethod
    def _down(yaw: float) -> Rotation:
        return Rotation.from_euler("z", yaw) * DOWN

    def _go(self, obs: Observation, phase: str, position: np.ndarray, rotation: Rotation, gripper: float, v_max: float = V_MAX, w_max: float = W_MAX) -> Command:
        self.phase = phase
        linear = _clip_norm(K_LIN * (np.asarray(position) - obs.ee_position_base), v_max)
        angular = _clip_norm(K_ROT * (rotation * _rotation(obs.ee_quat_base).inv()).as_rotvec(), w_max)
        return Command(twist_base=np.concatenate([linear, angular]), gripper=gripper)

    def _hold(self, obs: Observation, phase: str, gripper: float) -> Command:
        self.phase = phase
        return Command(twist_base=np.zeros(6), gripper=gripper)


@dataclass(frozen=True)
class RolloutResult:
    """Outcome of one expert episode."""

    task_id: str
    seed: int
    success: bool
    failure_cause: str | None
    steps: int
    sim_time_s: float


def rollout(robot, task_id: str, seed: int, frame_callback=None) -> RolloutResult:
    """Run the expert on `robot` (a `SimRobot` built with `task=task_id`) from scene `seed`.

    The episode ends at success, at a failure (see `world/tasks.py`), or when the expert is done
    and two more seconds have not brought success. `frame_callback(robot)` is called after
    every control step (e.g. to record video).
    """
    observation = robot.reset(seed)
    expert = ScriptedExpert(task_id, robot.control_rate_hz)
    expert.reset(observation)
    settle_steps = int(2.0 * robot.control_rate_hz)
    steps = 0
    status = robot.task.evaluate(robot.world)
    while not status.done:
        command = expert.act(observation)
        robot.command(command.twist_base, command.gripper)
        observation = robot.observe()
        status = robot.task_status
        steps += 1
        if frame_callback is not None:
            frame_callback(robot)
        if expert.done:
            settle_steps -= 1
            if settle_steps <= 0:
                break
    return RolloutResult(task_id, seed, status.success, status.failure_cause or (None if status.success else "incomplete"), steps, observation.time_s)
