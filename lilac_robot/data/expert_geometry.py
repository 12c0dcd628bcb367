# Exercised by tests/test_expert.py
"""Grasp, placement and pour geometry of the scripted expert, from privileged observations (base frame, m, rad).

A `Grasp` is where the TCP closes on the carried object (`grasp_for`): its point, the hand yaw psi
with q_tcp = Rz(psi) Rx(pi), the object's width between the fingers and the tolerances a person
would accept; `straddles` says whether the open fingers are around it. `place_target` is where a
carried object goes (inside the safety filter's reach, `reachable_on_tray`), `placed` whether it is
there. A `PourFrame` is the pour's
geometry (`pour_frame`): the horizontal direction d the cup's mouth turns to (the side of the
target with more room for the tilted wrist), the tilt axis u = z x d, the cup's signed tilt about
u, its pour edge and where that edge goes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from lilac_robot.robot.base import Observation
from lilac_robot.robot.safety_limits import SafetyLimits
from lilac_robot.world import objects, rotations
from lilac_robot.world.tasks import TASK_SPECS

STRADDLE_MARGIN_M: Final[float] = 0.002  # kept between a finger pad and the object it straddles
PAD_TOLERANCE_M: Final[float] = 0.008  # grasp point off the pads' centre along their width (pads are 17 mm wide)
STRADDLE_HEIGHT_M: Final[float] = 0.008  # grasp point within this of the TCP's height (pads are 17 mm tall)
GRASP_YAW_TOLERANCE_RAD: Final[float] = 0.2  # hand yaw off the grasp's that still closes across the object; the
CUP_YAW_TOLERANCE_RAD: Final[float] = 0.08  # the cup's: the fingers' line is the pour's tilt axis ...
CUP_PAD_TOLERANCE_M: Final[float] = 0.003  # ... and through the cup's axis
OPEN_GAP_M: Final[float] = 0.0798  # between the finger pads of the open hand
TILT_DEADBAND_RAD: Final[float] = 0.1  # hand tilt (roll/pitch) left alone while reaching for a grasp
BOWL_GRASP_BELOW_RIM_M: Final[float] = 0.012  # the grasp on the bowl's wall, below its rim
CUP_GRASP_BELOW_RIM_M: Final[float] = 0.02  # the grasp around the cup's body, below its rim
POUR_BOTTOM_CLEARANCE_M: Final[float] = 0.02  # upright cup's bottom above the target's rim at the pour pose
POUR_EDGE_BEFORE_CENTRE_M: Final[float] = 0.03  # pour edge short of the target's centre (marbles fly on along d)
MIN_POUR_PLACE_TOLERANCE_M: Final[float] = 0.01  # the upright cup's place before the pour, sideways, at the least
POUR_EDGE_ABOVE_RIM_M: Final[float] = 0.05  # tilted past ~70 degrees: the hand hangs this low below the edge
POUR_WRIST_ALONG_M: Final[float] = 0.20  # tilted to the pour angle, the wrist (link 7) is this far along d from the target ...
POUR_WRIST_BELOW_EDGE_M: Final[float] = 0.10  # ... and reaches this far below the pour edge

BANANA_PLACE_TOLERANCE_M: Final[float] = 0.03  # basket's inner half width 10 cm - banana's half length 6 cm - 1 cm
TRAY_PLACE_TOLERANCE_M: Final[float] = 0.03
PLACE_CLEARANCE_M: Final[float] = 0.02  # a carried object off its target keeps this clear of the target's rim or walls
WORKSPACE_MARGIN_M: Final[float] = 0.02  # a placement keeps the TCP this far inside the safety box ...
TRAY_MARGIN_M: Final[float] = 0.05  # ... and the placed object's centre this far inside the tray
_WORKSPACE: Final[SafetyLimits] = SafetyLimits()  # the default limits every backend runs under


def wrap_half_turn(angle: float) -> float:
    """Angle modulo pi, in (-pi/2, pi/2]: grasps and aligned boxes are symmetric under a half turn."""
    return angle - math.pi * math.ceil((angle - math.pi / 2) / math.pi)


@dataclass(frozen=True)
class Grasp:
    """Where to grasp: TCP position (m), hand yaw psi (rad), expected finger opening when closed (m),
    how far the object rises above the grasp point (m), and the yaw error (rad) the grasp tolerates."""

    point: np.ndarray
    yaw: float
    width: float
    rises_above: float
    yaw_tolerance: float = GRASP_YAW_TOLERANCE_RAD
    pad_tolerance: float = PAD_TOLERANCE_M


@dataclass(frozen=True)
class PourFrame:
    """Pour geometry of the current observation (base frame).

    Attributes:
        direction: d, horizontal unit vector the cup's mouth turns to (target towards the base).
        axis: u = z x d, the tilt axis (horizontal; the fingers close along it).
        tilt: signed tilt of the cup's axis about u, rad (0 upright, > 0 mouth towards d).
        edge: the cup's pour edge (rim point on the d side), m.
        edge_target: where the pour edge goes for the pour, m.
    """

    direction: np.ndarray
    axis: np.ndarray
    tilt: float
    edge: np.ndarray
    edge_target: np.ndarray


def closing_tolerance(grasp: Grasp) -> float:
    """How far (m) the grasp point may lie off the fingers' centre along their closing axis with the
    object still between the open pads: half the open gap minus half the object, minus a margin."""
    return max(0.001, (OPEN_GAP_M - grasp.width) / 2 - STRADDLE_MARGIN_M)


def grasp_frame_offsets(grasp: Grasp, offset_base: np.ndarray) -> tuple[float, float]:
    """(along the grasp's closing axis, along its pad axis) of a horizontal offset (m)."""
    closing = np.array([-math.sin(grasp.yaw), math.cos(grasp.yaw)])
    pad = np.array([math.cos(grasp.yaw), math.sin(grasp.yaw)])
    return float(closing @ offset_base[:2]), float(pad @ offset_base[:2])


def straddles(obs: Observation, grasp: Grasp, yaw_error: float) -> bool:
    """The open fingers straddle the object at the grasp, so a person would close now: the grasp
    point lies between the pads along the closing axis (`closing_tolerance`), within
    the grasp's pad tolerance along the pads' width and `STRADDLE_HEIGHT_M` of the TCP's height, the hand's
    yaw is within the grasp's yaw tolerance and its tilt under 2 `TILT_DEADBAND_RAD`."""
    offset = grasp.point - obs.ee_position_base
    along_closing, along_pad = grasp_frame_offsets(grasp, offset)
    hand_axis = rotations.rotate(obs.ee_quat_base, rotations.Z_AXIS)
    tilt = math.acos(max(-1.0, min(1.0, -float(hand_axis[2]))))
    return (
        abs(along_closing) <= closing_tolerance(grasp)
        and abs(along_pad) <= grasp.pad_tolerance
        and abs(float(offset[2])) <= STRADDLE_HEIGHT_M
        and yaw_error <= grasp.yaw_tolerance
        and tilt <= 2 * TILT_DEADBAND_RAD
    )


def missed_grasp_width_m(grasp: Grasp) -> float:
    """A finger opening below this means the fingers closed past the object: a missed grasp."""
    return 0.6 * grasp.width - 0.002


def grasp_yaw_near(tcp_yaw: float, finger_axis_yaw: float) -> float:
    """Hand yaw closing the fingers along the horizontal direction `finger_axis_yaw`, nearest `tcp_yaw`."""
    return tcp_yaw + wrap_half_turn(finger_axis_yaw - math.pi / 2 - tcp_yaw)


def hand_yaw(obs: Observation) -> float:
    """psi with q_tcp = Rz(psi) Rx(pi) (meaningful while the hand points down)."""
    return rotations.yaw(obs.ee_quat_base)


def pour_frame(task_id: str, obs: Observation) -> PourFrame:
    container = TASK_SPECS[task_id].target_container
    assert container is not None, f"{task_id} is not a pour task"
    target_name, shape = container
    target = np.asarray(obs.object_positions_base[target_name], dtype=float)
    reach = max(math.hypot(target[0], target[1]), 1e-9)
    tangent = np.array([-target[1], target[0], 0.0]) / reach  # a sideways pour turns the wrist, not the elbow
    edge_z = target[2] + shape.height + POUR_EDGE_ABOVE_RIM_M
    direction = max(
        (-tangent, tangent),
        key=lambda d: wrist_clearance(obs, target_name, target + POUR_WRIST_ALONG_M * d, edge_z - POUR_WRIST_BELOW_EDGE_M),
    )
    axis = rotations.cross(rotations.Z_AXIS, direction)
    cup_axis = rotations.rotate(obs.object_quats_base["cup"], rotations.Z_AXIS)
    tilt = math.atan2(float(cup_axis @ direction), float(cup_axis[2]))
    cup = np.asarray(obs.object_positions_base["cup"], dtype=float)
    edge = cup + objects.CUP.height * cup_axis + objects.CUP.outer_radius * rotations.cross(axis, cup_axis)
    edge_target = target - POUR_EDGE_BEFORE_CENTRE_M * direction
    edge_target[2] = target[2] + shape.height + edge_height_above_rim(tilt)
    return PourFrame(direction, axis, tilt, edge, edge_target)


def pour_place_tolerance(task_id: str) -> float:
    """How far sideways (m) the upright cup may stand off its pour place when the tilt starts: half the
    room between the pour edge's target and the target's near inner wall, (r_inner - `POUR_EDGE_BEFORE_CENTRE_M`) / 2,
    and at least `MIN_POUR_PLACE_TOLERANCE_M` (the tilt's edge servo takes up the rest: bowl 2 cm, mug 1 cm)."""
    container = TASK_SPECS[task_id].target_container
    assert container is not None, f"{task_id} is not a pour task"
    return max(MIN_POUR_PLACE_TOLERANCE_M, (container[1].inner_radius - POUR_EDGE_BEFORE_CENTRE_M) / 2)


def wrist_clearance(obs: Observation, target_name: str, wrist: np.ndarray, wrist_bottom_z: float) -> float:
    """Horizontal room (m) between the tilted wrist at `wrist` and the nearest neighbour taller than
    `wrist_bottom_z` (inf when none is): the pour turns its mouth to the side with more room."""
    room = math.inf
    for name, (radius, height) in POUR_OBSTACLES.items():
        position = np.asarray(obs.object_positions_base[name])
        if name != target_name and position[2] + height > wrist_bottom_z:
            room = min(room, float(np.hypot(*(wrist[:2] - position[:2]))) - radius)
    return room


def edge_height_above_rim(tilt: float) -> float:
    """Pour edge height above the target's rim at `tilt`, m.

    The cup's wall below the edge hangs over the target's opening; at tilt theta it reaches
    CUP.height cos(theta) below the edge, so the edge keeps that (plus the bottom clearance) above
    the rim until the hand's own clearance, POUR_EDGE_ABOVE_RIM_M, is the larger.
    """
    return max(POUR_EDGE_ABOVE_RIM_M, POUR_BOTTOM_CLEARANCE_M + objects.CUP.height * math.cos(min(abs(tilt), math.pi / 2)))


def grasp_for(task_id: str, obs: Observation, pour: PourFrame | None = None) -> Grasp:
    """The grasp for `task_id`'s carried object; the cup's needs the pour's frame `pour`."""
    carried = TASK_SPECS[task_id].carried
    position = np.asarray(obs.object_positions_base[carried], dtype=float)
    quat = np.asarray(obs.object_quats_base[carried], dtype=float)
    yaw = rotations.yaw(quat)
    hand = hand_yaw(obs)
    if carried == "banana":  # fingers across the middle segment
        point = position + rotations.rotate(quat, [0.0, 0.0, objects.BANANA_RADIUS_M])
        return Grasp(point, grasp_yaw_near(hand, yaw + math.pi / 2), 2 * objects.BANANA_RADIUS_M, objects.BANANA_RADIUS_M)
    if carried == "basket":  # the handle bar nearer the robot, fingers across the bar
        handle_x = objects.basket_handle_x()
        ends = [position + rotations.rotate(quat, [sign * handle_x, 0.0, objects.BASKET_HANDLE_HEIGHT_M]) for sign in (-1.0, 1.0)]
        point = min(ends, key=lambda p: float(np.hypot(p[0], p[1])))
        return Grasp(point, grasp_yaw_near(hand, yaw), 2 * objects.BASKET_HANDLE_RADIUS_M, objects.BASKET_HANDLE_RADIUS_M)
    if carried == "bowl":  # the rim on the bowl's -y side (towards the tray), fingers across the wall
        ring = objects.BOWL.outer_radius - objects.BOWL.wall / 2
        below_rim = BOWL_GRASP_BELOW_RIM_M
        point = position + np.array([0.0, -ring, objects.BOWL.height - below_rim])
        return Grasp(point, grasp_yaw_near(hand, math.pi / 2), objects.BOWL.wall, below_rim)
    # cup: around its body near the top, fingers along the pour's tilt axis
    below_rim = CUP_GRASP_BELOW_RIM_M
    point = position + rotations.rotate(quat, [0.0, 0.0, objects.CUP.height - below_rim])
    axis = (pour or pour_frame(task_id, obs)).axis
    return Grasp(
        point,
        grasp_yaw_near(hand, math.atan2(axis[1], axis[0])),
        2 * objects.CUP.outer_radius,
        below_rim,
        CUP_YAW_TOLERANCE_RAD,
        CUP_PAD_TOLERANCE_M,
    )


# The tall objects the tilted wrist could hit: name -> (footprint radius, top above the body origin), m.
POUR_OBSTACLES: Final[dict[str, tuple[float, float]]] = {
    "bowl": (objects.BOWL.outer_radius, objects.BOWL.height),
    "mug": (objects.MUG.outer_radius + 0.03, objects.MUG.height),
    "basket": (float(np.hypot(*objects.BASKET_SIZE_M[:2])) / 2, objects.BASKET_HANDLE_HEIGHT_M + objects.BASKET_HANDLE_RADIUS_M),
}


def place_target(task_id: str, obs: Observation) -> tuple[np.ndarray, float, float]:
    """(where the carried object's origin goes, the horizontal error its placement tolerates, the
    funnel's apex there: how high above the target it must stay when off by that much), m.

    The banana is released 6 cm above the basket's floor, anywhere within `BANANA_PLACE_TOLERANCE_M`
    of its centre at any yaw (it is 12 cm long, the basket 28 x 20 cm inside), its bottom clear
    of the walls when off; the basket and the bowl go on the tray's reachable centre within
    `TRAY_PLACE_TOLERANCE_M`, their bottoms clear of the tray's edge when off.
    """
    if task_id == "pick-banana":
        basket = np.asarray(obs.object_positions_base["basket"])
        target = basket + np.array([0.0, 0.0, objects.BASKET_WALL_M + 0.06])
        wall_top = basket[2] + objects.BASKET_SIZE_M[2]
        return target, BANANA_PLACE_TOLERANCE_M, wall_top - target[2] + objects.BANANA_RADIUS_M + PLACE_CLEARANCE_M
    tray = np.asarray(obs.object_positions_base["tray"])
    top = tray + np.array([0.0, 0.0, objects.TRAY_SIZE_M[2]])
    lift = 0.012 if task_id == "pick-fruit-basket" else 0.008
    return reachable_on_tray(task_id, obs, top + np.array([0.0, 0.0, lift])), TRAY_PLACE_TOLERANCE_M, PLACE_CLEARANCE_M


def reachable_on_tray(task_id: str, obs: Observation, target: np.ndarray) -> np.ndarray:
    """`target` (the tray's centre) moved, along the tray, just enough that the TCP holding the
    carried object there stays `WORKSPACE_MARGIN_M` inside where the safety filter lets the TCP
    go with the hand as it is held now (its workspace box bounds the hand's geometry).

    The TCP sits at a fixed offset from the held object (the bowl is held by its rim, 7 cm from
    its centre), so a tray near the box's edge would otherwise ask the hand out of the box. The
    object's centre stays `TRAY_MARGIN_M` inside the tray's footprint (the success check wants
    it over the tray)."""
    offset = obs.ee_position_base - np.asarray(obs.object_positions_base[TASK_SPECS[task_id].carried])
    tcp_lower, tcp_upper = _WORKSPACE.tcp_bounds_base(rotations.matrix(obs.ee_quat_base))
    lower = tcp_lower + WORKSPACE_MARGIN_M - offset
    upper = tcp_upper - WORKSPACE_MARGIN_M - offset
    reachable = target.copy()
    reachable[:2] = np.clip(target[:2], lower[:2], upper[:2])
    tray_quat = obs.object_quats_base["tray"]
    local = rotations.rotate(rotations.inverse(tray_quat), reachable - target)
    half = np.array(objects.TRAY_SIZE_M[:2]) / 2 - TRAY_MARGIN_M
    local[:2] = np.clip(local[:2], -half, half)
    local[2] = 0.0
    return target + rotations.rotate(tray_quat, local)


def placed(task_id: str, obs: Observation) -> bool:
    """The carried object is where the task wants it (judged from poses only)."""
    position = np.asarray(obs.object_positions_base[TASK_SPECS[task_id].carried])
    if task_id == "pick-banana":
        host, half = "basket", (objects.BASKET_SIZE_M[0] / 2 - 0.02, objects.BASKET_SIZE_M[1] / 2 - 0.02)
        top = objects.BASKET_SIZE_M[2]
    else:
        host, half = "tray", (objects.TRAY_SIZE_M[0] / 2, objects.TRAY_SIZE_M[1] / 2)
        top = objects.TRAY_SIZE_M[2] + 0.03
    host_quat = obs.object_quats_base[host]
    local = rotations.rotate(rotations.inverse(host_quat), position - np.asarray(obs.object_positions_base[host]))
    return bool(abs(local[0]) < half[0] and abs(local[1]) < half[1] and local[2] < top)
