"""The scripted expert: a closed-loop waypoint controller on privileged object poses.

It issues the same `Command(twist_base, gripper)` a person would: approach, descend, grasp, lift,
transport, then place (pick tasks) or lower to a pour pose, tilt, pour and tilt back (pour tasks),
turning the gripper where the task needs it (aligning the banana with the basket, the basket with
the tray).

Every decision is re-derived from the current `Observation` (state-based phases with progress
checks), so an imperfectly driven robot still gets a sensible desired command:

* holding is inferred, not remembered: the fingers have stopped closing at the width the grasp
  expects and the grasp point is at the TCP;
* a finished placement is recognised from the object's pose (e.g. the banana inside the basket);
* the only memory is the previous gripper width (to see that closing has stopped), the previous
  phase (hysteresis between lifting and transporting, and while closing on a grasp), the pour dwell (control steps spent at the pour angle) and whether the pour has been done.

Grasping and placing, as a person does: along a *funnel* onto the target, so the hand centres while
it descends and the wanted motion varies smoothly with the state (no hover point to reach first,
no sharp switch from "align" to "lower" for a learned control space to get wrong). With an offset
`ratio` = offset / tolerance and the `overshoot` beyond the tolerance, the hand (or the carried
object) may be at most

    h = min(cap, apex clip(2 ratio - 1, 0, 1) + FUNNEL_SLOPE overshoot)        (`_funnel_height`)

above its target and is steered towards (target_xy, target_z + h): within half the tolerance it
descends freely, at the tolerance it keeps clear of the object by `apex`, and further off it stays
higher, up to `cap`; above the funnel it descends while centring, below it rises while centring.
Speed goes from `V_MAX` far above the target to `V_FINE` near it.

* Grasps. The grasp point's horizontal offset is split along the grasp's closing axis (c) and its
  pad axis (p). The fingers pass the object when |c| <= t_c (half the open gap minus half the
  object, minus `STRADDLE_MARGIN_M`: ~2 cm for the banana, 3 mm for the cup) and the yaw error is
  within the grasp's tolerance (0.2 rad; 0.08 rad for the cup, whose fingers' line is the pour's
  tilt axis), so ratio = max(|c| / t_c, yaw error / yaw tolerance); the overshoot adds the pad-axis
  offset beyond t_p (`PAD_TOLERANCE_M`, 3 mm for the cup) and `YAW_AS_OFFSET_M_PER_RAD` per radian
  of yaw beyond tolerance; apex = the object's rise above the grasp point +
  `FINGERTIPS_BELOW_TCP_M` + `STRADDLE_MARGIN_M`; cap = `HOVER_M`. The fingers close once the hand
  straddles the object (`straddles`: both tolerances, within `STRADDLE_HEIGHT_M` of the grasp
  height, hand tilt under 2 `TILT_DEADBAND_RAD`), which is where a person closes, not only at the
  exact grasp point; once closing, a drift of up to 15 mm / 0.15 rad keeps the fingers closing.
  Reaching, the last few mm sideways go at a deliberate `V_ALIGN_MIN` and a hand tilt under
  `TILT_DEADBAND_RAD` is left alone: a wanted motion of a few mm/s dominated by a 3-degree wrist
  roll is one nobody can follow.
* Placements (`_carry`, `expert_geometry.place_target`). The carried object's origin goes to its target within a
  tolerance of what the task's success check allows, at any yaw (the banana anywhere within 3 cm of
  the basket's centre, the basket and the bowl within 3 cm of the tray's reachable centre, the cup
  sideways within `pour_place_tolerance` of its pour pose: half the room between the pour edge's
  target and the target's near inner wall, 2 cm over the bowl, 1 cm over the mug, and within
  `POUR_START_HEIGHT_M` in height); apex = `PLACE_CLEARANCE_M` above the target's rim or walls; cap =
  the carry height. A just-grasped object is lifted straight up first.

Control law. Target TCP pose (p*, q*) per phase; twist v = clip(K_LIN (p* - p), V_MAX),
w = clip(K_ROT rotvec(q* q^-1), W_MAX), base frame. Grasp orientations are "hand down, yawed by
psi": q* = Rz(psi) Rx(pi) (fingers close along Rz(psi) y). Carried objects are steered by their
own position: p* = p + (object target - object position).

Pouring (sideways, so the wrist turns rather than the elbow). The cup's mouth turns along d, the
horizontal tangent at the target (perpendicular to the base-to-target direction), with the sign
that leaves the tilted wrist more room from the tall neighbours (`wrist_clearance`); the tilt
axis is u = z x d, so a tilt theta about u takes the cup's axis a = Rot(u, theta) z towards d.
The fingers close along u (the grasp yaw is chosen so): the hand turns about the line between its
fingertips. The *pour edge* is the cup's rim point on the d side, e = cup + h a + r (u x a). The
upright cup is carried to where its pour edge is `POUR_EDGE_BEFORE_CENTRE_M` short of the
target's centre (marbles leave with a velocity along d) and its bottom `POUR_BOTTOM_CLEARANCE_M`
above the target's rim; it is then tilted about the pour edge (the edge held in place by
v = K_LIN (e* - e) + w x (p - e)) while the edge sinks to `POUR_EDGE_ABOVE_RIM_M` above the rim
(`edge_height_above_rim`), slowly past `POUR_SLOW_FROM_RAD` where the marbles slide out, to
`POUR_ANGLE_RAD`; held there for `POUR_DWELL_S`, and tilted back upright. If the edge drifts
`POUR_EDGE_LOST_M` off while tilted (a person steering cannot always hold it), the tilt is held
and the edge brought back to within `POUR_EDGE_RECENTRED_M` while nothing pours yet (tilt under
`POUR_SLOW_FROM_RAD`), and the cup levelled first once it would pour off target: levelling at any
tilt would have a steering user tilt and the expert level the cup in turn until the time runs out. The marbles do not
collide with the robot (see `world/objects.py`), so the fingers around the mouth never block them.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from lilac_robot.data.expert_geometry import (
    PLACE_CLEARANCE_M,
    Grasp,
    PourFrame,
    STRADDLE_MARGIN_M,
    TILT_DEADBAND_RAD,
    closing_tolerance,
    grasp_for,
    grasp_frame_offsets,
    grasp_yaw_near,
    hand_yaw,
    missed_grasp_width_m,
    place_target,
    placed,
    pour_frame,
    pour_place_tolerance,
    straddles,
    wrap_half_turn,
)
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.base import GRIPPER_CLOSED, GRIPPER_OPEN, Command, Observation
from lilac_robot.world import objects, rotations
from lilac_robot.world.tasks import TASK_SPECS

K_LIN: Final[float] = 2.5  # 1/s
K_ROT: Final[float] = 2.5  # 1/s
V_MAX: Final[float] = 0.20  # m/s, under the safety filter's 0.25
V_FINE: Final[float] = 0.08  # m/s near objects (descend, lower)
W_MAX: Final[float] = 0.8  # rad/s
W_POUR: Final[float] = 0.5  # rad/s while tilting the cup ...
W_POUR_SLOW: Final[float] = 0.15  # ... and past POUR_SLOW_FROM_RAD, where the marbles start to slide out
POUR_SLOW_FROM_RAD: Final[float] = math.radians(80.0)
HOVER_M: Final[float] = 0.10  # the funnel's top: the approach height above the grasp point
FUNNEL_SLOPE: Final[float] = 2.0  # funnel height above its target per metre of untolerated offset
YAW_AS_OFFSET_M_PER_RAD: Final[float] = 0.15  # an untolerated yaw error of a grasp counts as this much offset
FINGERTIPS_BELOW_TCP_M: Final[float] = 0.009  # the pads reach this far past the TCP (scene_build.FINGER_PAD_*)
CARRY_BOTTOM_Z_M: Final[float] = 0.20  # carried objects' bottoms clear the bowl on its pedestal (0.16 m)
LIFT_START_BELOW_M: Final[float] = 0.04  # start lifting when this far below carry height ...
LIFT_END_BELOW_M: Final[float] = 0.01  # ... and keep lifting until this close to it
RELEASE_HEIGHT_M: Final[float] = 0.005  # a carried object is released within this of its target height
POUR_START_HEIGHT_M: Final[float] = 0.015  # the upright cup's place before the pour, in height (sideways: pour_place_tolerance)
OPEN_WIDTH_M: Final[float] = 0.075
CLOSING_DRIFT_M: Final[float] = 0.015  # once closing, keep on within these
CLOSING_YAW_DRIFT_RAD: Final[float] = 0.15
V_ALIGN_MIN: Final[float] = 0.02  # m/s: the last mm sideways onto a grasp, deliberately
FINE_BELOW_M: Final[float] = 0.035  # within this height above the grasp point the hand moves at V_FINE
POUR_ANGLE_RAD: Final[float] = math.radians(110.0)
POUR_DWELL_S: Final[float] = 1.5
POUR_EDGE_LOST_M: Final[float] = 0.04  # tilted with the pour edge this far off: bring it back (or level the cup) ...
POUR_EDGE_RECENTRED_M: Final[float] = 0.015  # ... until it is this close again
HAND_DOWN: Final[np.ndarray] = np.array([0.0, 1.0, 0.0, 0.0])  # Rx(pi)


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


def _hand_down(yaw: float) -> np.ndarray:
    """Rz(yaw) Rx(pi): hand pointing down, fingers closing along Rz(yaw) y."""
    return rotations.multiply(rotations.about_z(yaw), HAND_DOWN)


def _funnel_height(ratio: float, overshoot: float, apex: float, cap: float) -> float:
    """The funnel's height (m) above its target for an offset `ratio` = offset / tolerance and
    `overshoot` (m) beyond the tolerance: min(cap, apex clip(2 ratio - 1, 0, 1) + FUNNEL_SLOPE overshoot+).

    0 within half the tolerance (descend freely), rising continuously to `apex` (clear of the object
    or the target's rim) at the tolerance, and by `FUNNEL_SLOPE` per metre beyond it, up to `cap`.
    """
    return min(cap, apex * min(1.0, max(0.0, 2.0 * ratio - 1.0)) + FUNNEL_SLOPE * max(0.0, overshoot))


class ScriptedExpert:
    """Solves one task from privileged observations; `act` once per control step.

    Attributes:
        task_id: one of `intents.TASK_IDS`.
        phase: name of the phase the last `act` chose (see `PHASES`).
        done: True once the task's motion is complete (placed and retreated, or poured and upright).
    """

    PHASES: Final[tuple[str, ...]] = (
        "open-gripper",
        "approach",
        "descend",
        "close",
        "lift",
        "transport",
        "lower",
        "release",
        "retreat",
        "tilt",
        "pour",
        "untilt",
        "done",
    )

    def __init__(self, task_id: str, control_rate_hz: float = 10.0):
        if task_id not in TASK_IDS:
            raise ValueError(f"unknown task id {task_id!r}; valid: {', '.join(TASK_IDS)}")
        self.task_id = task_id
        self.control_rate_hz = control_rate_hz
        self.carried = TASK_SPECS[task_id].carried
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
        pour = pour_frame(self.task_id, obs) if TASK_SPECS[self.task_id].pours else None
        grasp = grasp_for(self.task_id, obs, pour)
        object_in_hand = self._holding(obs, grasp)
        if pour is not None:
            command = self._pour_step(obs, grasp, object_in_hand, pour)
        else:
            command = self._place_step(obs, grasp, object_in_hand)
        self._previous_width = obs.gripper_width
        return command

    def _holding(self, obs: Observation, grasp: Grasp) -> bool:
        settled = abs(obs.gripper_width - self._previous_width) < 0.001
        closed_on_it = missed_grasp_width_m(grasp) < obs.gripper_width < grasp.width + 0.004
        at_tcp = np.linalg.norm(grasp.point - obs.ee_position_base) < 0.025
        return bool(settled and closed_on_it and at_tcp)

    def _reach_for(self, obs: Observation, grasp: Grasp) -> Command:
        """Not holding the object: open the hand, reach along the funnel, close once straddling."""
        tcp = obs.ee_position_base
        yaw_error = abs(wrap_half_turn(grasp.yaw - hand_yaw(obs)))
        closing = self.phase == "close"
        at_grasp = (
            (np.linalg.norm(grasp.point - tcp) < CLOSING_DRIFT_M and yaw_error < CLOSING_YAW_DRIFT_RAD)
            if closing
            else straddles(obs, grasp, yaw_error)
        )
        if at_grasp and obs.gripper_width > missed_grasp_width_m(grasp):
            return self._go(obs, "close", grasp.point, _hand_down(grasp.yaw), GRIPPER_CLOSED, V_FINE)
        if obs.gripper_width < OPEN_WIDTH_M:
            return self._go(obs, "open-gripper", tcp, _hand_down(grasp.yaw), GRIPPER_OPEN)
        return self._funnel(obs, grasp, yaw_error)

    def _funnel(self, obs: Observation, grasp: Grasp, yaw_error: float) -> Command:
        """Steer the TCP towards (grasp_xy, grasp_z + h), h the funnel height of the module docstring."""
        tcp = obs.ee_position_base
        along_closing, along_pad = grasp_frame_offsets(grasp, grasp.point - tcp)
        closing_room = closing_tolerance(grasp)
        ratio = max(abs(along_closing) / closing_room, yaw_error / grasp.yaw_tolerance)
        overshoot = math.hypot(
            max(0.0, abs(along_closing) - closing_room), max(0.0, abs(along_pad) - grasp.pad_tolerance)
        ) + YAW_AS_OFFSET_M_PER_RAD * max(0.0, yaw_error - grasp.yaw_tolerance)
        apex = grasp.rises_above + FINGERTIPS_BELOW_TCP_M + STRADDLE_MARGIN_M
        height = _funnel_height(ratio, overshoot, apex, HOVER_M)
        target = np.array([grasp.point[0], grasp.point[1], grasp.point[2] + height])
        above = tcp[2] - grasp.point[2]
        v_max = V_FINE + (V_MAX - V_FINE) * min(1.0, max(0.0, (above - FINE_BELOW_M) / HOVER_M))
        return self._reach(obs, "approach" if height >= HOVER_M else "descend", target, grasp.yaw, v_max)

    def _place_step(self, obs: Observation, grasp: Grasp, object_in_hand: bool) -> Command:
        tcp = obs.ee_position_base
        if not object_in_hand and placed(self.task_id, obs):
            above = np.array([tcp[0], tcp[1], grasp.point[2] + HOVER_M])
            if tcp[2] < above[2] - 0.01:
                return self._go(obs, "retreat", above, obs.ee_quat_base, GRIPPER_OPEN, V_FINE)
            return self._hold(obs, "done", GRIPPER_OPEN)
        if not object_in_hand:
            if self.phase == "release" and obs.gripper_width < OPEN_WIDTH_M:
                return self._hold(obs, "release", GRIPPER_OPEN)
            return self._reach_for(obs, grasp)
        target, tolerance, apex = place_target(self.task_id, obs)
        carrying = self._carry(obs, target, obs.ee_quat_base, tolerance, apex)
        if carrying is not None:
            return carrying
        return self._hold(obs, "release", GRIPPER_OPEN)

    def _carry(
        self,
        obs: Observation,
        target: np.ndarray,
        hand_quat: np.ndarray,
        tolerance: float,
        apex: float,
        height_tolerance: float = RELEASE_HEIGHT_M,
    ) -> Command | None:
        """Holding: lift the object clear, carry it over the target and lower it onto `target` along a
        funnel; None once its origin is within `tolerance` sideways and `height_tolerance` of `target`.

        The object is steered towards (target_xy, target_z + h), h = `_funnel_height` of its
        horizontal error e: the full carry height while far off, `apex` (clear of the target's rim or
        walls) at e = tolerance and 0 within tolerance / 2, so it descends while it centres. Where
        the funnel wants the full carry height and the object is well below it (just picked up),
        it is lifted straight up first (hysteresis: from `LIFT_START_BELOW_M` under carry height
        on to `LIFT_END_BELOW_M` under it, so the sag of a fast transport cannot toggle the two).
        """
        tcp = obs.ee_position_base
        position = np.asarray(obs.object_positions_base[self.carried])
        carry_z = max(CARRY_BOTTOM_Z_M, target[2])
        error = float(np.hypot(*(target[:2] - position[:2])))
        if error <= tolerance and abs(position[2] - target[2]) <= height_tolerance:
            return None
        cap = carry_z - target[2]
        height = _funnel_height(error / tolerance, error - tolerance, apex, cap)
        below_carry = carry_z - position[2]
        if height >= cap and (below_carry > LIFT_START_BELOW_M or (self.phase == "lift" and below_carry > LIFT_END_BELOW_M)):
            return self._go(obs, "lift", tcp + np.array([0.0, 0.0, below_carry]), hand_quat, GRIPPER_CLOSED)
        goal = np.array([target[0], target[1], target[2] + height])
        v_max = V_FINE + (V_MAX - V_FINE) * min(1.0, max(0.0, (position[2] - target[2] - apex) / HOVER_M))
        return self._go(obs, "transport" if height >= cap else "lower", tcp + (goal - position), hand_quat, GRIPPER_CLOSED, v_max)

    # ------------------------------------------------------------------ pouring
    def _pour_step(self, obs: Observation, grasp: Grasp, object_in_hand: bool, frame: PourFrame) -> Command:
        tilted = abs(frame.tilt) > math.radians(5.0)
        if self._poured and not tilted:
            return self._hold(obs, "done", GRIPPER_CLOSED if object_in_hand else GRIPPER_OPEN)
        if not object_in_hand and abs(frame.tilt) < math.radians(20.0):
            return self._reach_for(obs, grasp)
        if self._poured:
            return self._tilt_about_edge(obs, frame, 0.0, "untilt")
        edge_error = float(np.linalg.norm(frame.edge_target - frame.edge))
        recentring = self.phase == "recentre" and edge_error > POUR_EDGE_RECENTRED_M
        if tilted and (edge_error > POUR_EDGE_LOST_M or recentring):
            if abs(frame.tilt) < POUR_SLOW_FROM_RAD:  # nothing spills yet: hold the tilt, bring the edge back
                return self._tilt_about_edge(obs, frame, frame.tilt, "recentre")
            return self._go(obs, "untilt", obs.ee_position_base, self._upright_hand(obs, frame), GRIPPER_CLOSED, w_max=W_POUR)
        if not tilted and self.phase not in ("tilt", "pour"):
            cup_target = frame.edge_target - objects.CUP.outer_radius * frame.direction
            cup_target[2] -= objects.CUP.height
            carrying = self._carry(
                obs, cup_target, self._upright_hand(obs, frame), pour_place_tolerance(self.task_id), PLACE_CLEARANCE_M, POUR_START_HEIGHT_M
            )
            if carrying is not None:
                return carrying
        if frame.tilt < POUR_ANGLE_RAD - math.radians(3.0) and self._pour_steps == 0:
            return self._tilt_about_edge(obs, frame, POUR_ANGLE_RAD, "tilt")
        self._pour_steps += 1
        if self._pour_steps >= POUR_DWELL_S * self.control_rate_hz:
            self._poured = True
        return self._tilt_about_edge(obs, frame, POUR_ANGLE_RAD, "pour")

    @staticmethod
    def _upright_hand(obs: Observation, frame: PourFrame) -> np.ndarray:
        """Hand pointing down, fingers along the tilt axis, at the yaw nearest the hand's own."""
        untilted = rotations.multiply(rotations.from_axis_angle(frame.axis, -frame.tilt), obs.ee_quat_base)
        return _hand_down(grasp_yaw_near(rotations.yaw(untilted), math.atan2(frame.axis[1], frame.axis[0])))

    def _tilt_about_edge(self, obs: Observation, frame: PourFrame, angle: float, phase: str) -> Command:
        """Turn the hand to `angle` about the tilt axis while the pour edge stays at its target."""
        hand_target = rotations.multiply(rotations.from_axis_angle(frame.axis, angle), self._upright_hand(obs, frame))
        w_max = W_POUR_SLOW if abs(frame.tilt) > POUR_SLOW_FROM_RAD else W_POUR
        angular = _clip_norm(K_ROT * rotations.rotvec(rotations.multiply(hand_target, rotations.inverse(obs.ee_quat_base))), w_max)
        linear = K_LIN * (frame.edge_target - frame.edge) + rotations.cross(angular, obs.ee_position_base - frame.edge)
        self.phase = phase
        return Command(twist_base=np.concatenate([_clip_norm(linear, V_MAX), angular]), gripper=GRIPPER_CLOSED)

    # ------------------------------------------------------------------ control law
    def _go(
        self,
        obs: Observation,
        phase: str,
        position: np.ndarray,
        quat: np.ndarray,
        gripper: float,
        v_max: float = V_MAX,
        w_max: float = W_MAX,
    ) -> Command:
        self.phase = phase
        linear = _clip_norm(K_LIN * (np.asarray(position) - obs.ee_position_base), v_max)
        angular = _clip_norm(K_ROT * rotations.rotvec(rotations.multiply(quat, rotations.inverse(obs.ee_quat_base))), w_max)
        return Command(twist_base=np.concatenate([linear, angular]), gripper=gripper)

    def _reach(self, obs: Observation, phase: str, position: np.ndarray, yaw: float, v_max: float = V_MAX) -> Command:
        """`_go` to a hand-down pose above or at a grasp, as a person reaches: the last few mm
        sideways at a deliberate `V_ALIGN_MIN` (never past the target in one control period), and a
        hand tilt below `TILT_DEADBAND_RAD` left alone (it does not matter for lowering onto the grasp)."""
        command = self._go(obs, phase, position, _hand_down(yaw), GRIPPER_OPEN, v_max)
        twist = command.twist_base.copy()
        lateral_error = np.asarray(position[:2]) - obs.ee_position_base[:2]
        distance = float(np.hypot(*lateral_error))
        speed = float(np.hypot(*twist[:2]))
        if distance > 1e-6 and speed < V_ALIGN_MIN:
            twist[:2] = lateral_error / distance * min(V_ALIGN_MIN, distance * self.control_rate_hz)
        if float(np.hypot(*twist[3:5])) < K_ROT * TILT_DEADBAND_RAD:
            twist[3:5] = 0.0
        return Command(twist_base=twist, gripper=GRIPPER_OPEN)

    def _hold(self, obs: Observation, phase: str, gripper: float) -> Command:
        self.phase = phase
        return Command(twist_base=np.zeros(6), gripper=gripper)
