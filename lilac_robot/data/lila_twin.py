"""The simulated twin of a LILA demonstration's workspace: where each of its task's objects stood.

`data/lila_objects.py` estimates points the gripper reached (grasp, release, pour: base frame, m).
This module turns them into placements of the simulation's objects (`world.layout.Placement`:
footprint centre, yaw, height of the object's bottom above the table) by undoing the grasp the
simulation's own expert makes on each object (`data/expert_geometry.grasp_for`), with g the
grasp point and psi the hand's yaw where the tool passed closest to it:

| object (task role)           | placement from the estimate                                          |
| ---------------------------- | -------------------------------------------------------------------- |
| banana (carried)             | centre (g_x, g_y), bottom g_z - r_banana, yaw psi (fingers across it) |
| basket (carried)             | handle bar at g: yaw psi + 90 deg, centre one half length from g along it, away from the base; bottom g_z - handle height |
| bowl (carried, on pedestal)  | g on its rim towards -y: centre g + (0, rim radius), bowl bottom g_z - (height - 12 mm), the pedestal under it |
| cup (carried)                | centre (g_x, g_y), bottom g_z - (height - 20 mm)                     |
| basket, tray (place target)  | the carried object's bottom at the release point r (its offset from the TCP kept from the grasp); the tray under it, the basket's rim at it |
| bowl, mug (pour target)      | centre under the pour point p, rim `POUR_RIM_BELOW_TCP_M` (8.8 cm, where the expert pours from) below it |

A bottom below the table top is put on the table (z = 0): the estimates cannot tell a support
lower than the table. Targets' yaws are not observed (0). Objects the task does not involve are
parked (`world.layout.twin_layout`).

States in the twin's frame. A model sees objects as the simulation reports them (`World.object_pose`:
each body's origin), so an import's object positions are moved into that frame
(`in_twin_frame`): object i's whole trajectory shifts by the constant p_i - e_i(0), with p_i
its body's position in the demonstration's twin layout and e_i(0) its estimate at step 0 (the
carried object's grasp point, the target's release or pour point, a parked object's import
median). The carried object still rides with the tool between grasp and release, so the
shift keeps its motion and only changes the point that is tracked. Without it a model trained on
the import met, in the twin, objects 2-12 cm (task objects) and 1.1-1.5 m (parked ones) from where
its training states had them, and its spaces delivered 38-42 % of the recorded motion on the
recorded joint path instead of 83-94 %. The placements are kept in the episode's metadata
(`twin_placements`), since step 0 no longer holds the estimates.

Error. `estimate_errors` runs the same estimation on generated demonstrations, whose true layout
is known, and reports how far each placement lands from the truth; docs/dataset-format.md gives
the figures. That measures the estimator against the simulation's expert, whose grasps this
inversion assumes; a person's grasp on the real objects differs by up to half an object's size.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Final

import numpy as np

from lilac_robot.data.episode import Episode
from lilac_robot.data.expert_geometry import BOWL_GRASP_BELOW_RIM_M, CUP_GRASP_BELOW_RIM_M
from lilac_robot.data.lila_objects import estimated_object_positions
from lilac_robot.world import objects, rotations
from lilac_robot.world.layout import PLACED_OBJECTS, Layout, Placement, sample_layout, twin_layout
from lilac_robot.world.marbles import settled_cup_contents
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS

POUR_RIM_BELOW_TCP_M: Final[float] = (
    0.088  # the target's rim below the TCP at the pour point: where the expert's pours put it (measured, `estimate_errors`)
)


def _closest_step(ee_position: np.ndarray, point: np.ndarray) -> int:
    return int(np.argmin(np.linalg.norm(ee_position - point, axis=1)))


def _carried_placement(task: str, grasp: np.ndarray, hand_yaw: float) -> tuple[dict[str, Placement], np.ndarray]:
    """Placements of the carried object (and the bowl's pedestal) from its grasp point, and the
    offset (3,) from the grasp point to the carried object's bottom centre."""
    carried = TASK_SPECS[task].carried
    if carried == "banana":
        offset = np.array([0.0, 0.0, -objects.BANANA_RADIUS_M])
        yaw = hand_yaw  # the fingers close across the banana: along hand yaw + 90 deg
    elif carried == "basket":
        yaw = hand_yaw + math.pi / 2  # the fingers close across the bar, along the basket's x axis
        along = objects.basket_handle_x() * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        away = along if np.linalg.norm(grasp[:2] + along[:2]) > np.linalg.norm(grasp[:2] - along[:2]) else -along
        offset = away - np.array([0.0, 0.0, objects.BASKET_HANDLE_HEIGHT_M])
    elif carried == "bowl":
        yaw = 0.0
        ring = objects.BOWL.outer_radius - objects.BOWL.wall / 2
        offset = np.array([0.0, ring, -(objects.BOWL.height - BOWL_GRASP_BELOW_RIM_M)])
    else:
        yaw = 0.0
        offset = np.array([0.0, 0.0, -(objects.CUP.height - CUP_GRASP_BELOW_RIM_M) - settled_cup_contents().cup_z])
    bottom = grasp + offset
    if carried == "bowl":
        placements = {
            "pedestal": Placement(float(bottom[0]), float(bottom[1]), 0.0, max(0.0, float(bottom[2]) - objects.PEDESTAL_HEIGHT_M))
        }
    else:
        placements = {carried: Placement(float(bottom[0]), float(bottom[1]), math.remainder(yaw, math.tau), max(0.0, float(bottom[2])))}
    return placements, offset


def _target_placement(task: str, point: np.ndarray, carried_offset: np.ndarray) -> dict[str, Placement]:
    """The target's placement from its release or pour point (module docstring)."""
    spec = TASK_SPECS[task]
    if spec.pours:
        height = objects.BOWL.height + objects.PEDESTAL_HEIGHT_M if spec.target == "bowl" else objects.MUG.height
        bottom = float(point[2]) - POUR_RIM_BELOW_TCP_M - height
        name = "pedestal" if spec.target == "bowl" else spec.target
        return {name: Placement(float(point[0]), float(point[1]), 0.0, max(0.0, bottom))}
    carried_bottom = point + carried_offset
    depth = objects.TRAY_SIZE_M[2] if spec.target == "tray" else objects.BASKET_SIZE_M[2]
    return {spec.target: Placement(float(carried_bottom[0]), float(carried_bottom[1]), 0.0, max(0.0, float(carried_bottom[2]) - depth))}


def twin_placements(
    task: str, estimates: np.ndarray, object_names: Sequence[str], ee_position: np.ndarray, ee_quat: np.ndarray
) -> dict[str, Placement]:
    """The placements of `task`'s objects from the static estimates (N, 3) at step 0 (the carried
    object's grasp point, the target's release or pour point; `Episode.object_positions[0]` of a
    LILA import) and the tool's path (T, 3) m and (T, 4) (w, x, y, z)."""
    spec = TASK_SPECS[task]
    names = list(object_names)
    grasp = estimates[names.index(spec.carried)]
    hand_yaw = rotations.yaw(ee_quat[_closest_step(ee_position, grasp)])
    placements, offset = _carried_placement(task, grasp, hand_yaw)
    placements.update(_target_placement(task, estimates[names.index(spec.target)], offset))
    return placements


def demonstration_layout(episode: Episode) -> Layout:
    """The twin layout of one imported LILA demonstration (`lila` condition, its task's objects placed):
    its `twin_placements` metadata (x m, y m, yaw rad, z m per object), or, for an episode still in the
    estimates' frame, the placements computed from them."""
    stored = episode.metadata.get("twin_placements")
    if isinstance(stored, dict):
        return twin_layout(episode.intent, {str(name): Placement(*map(float, values)) for name, values in stored.items()})
    placements = twin_placements(episode.intent, episode.object_positions[0], episode.object_names, episode.ee_position, episode.ee_quat)
    return twin_layout(episode.intent, placements)


def in_twin_frame(episode: Episode, world: World) -> Episode:
    """`episode` (an import, objects at their estimates) with its object positions in the twin's
    frame, as `World.object_pose` reports them in its demonstration layout (module docstring), and
    that layout's placements in `metadata["twin_placements"]`. `world` is any World (it is reset)."""
    layout = demonstration_layout(episode)
    world.reset_to_layout(layout)
    observed = np.array([world.object_pose(name)[0] for name in episode.object_names])
    positions = episode.object_positions + (observed - episode.object_positions[0])[None, :, :]
    placed = {name: [p.x, p.y, p.yaw, p.z] for name, p in layout.placements.items() if p.z >= 0.0}
    return dataclasses.replace(episode, object_positions=positions, metadata={**episode.metadata, "twin_placements": placed})


def _wrapped_half_turn_deg(angles_rad: np.ndarray, centre_rad: float) -> np.ndarray:
    """Angles minus `centre_rad`, wrapped to [-90, 90) deg (the hand closes the same way turned by half a turn)."""
    return (np.degrees(angles_rad - centre_rad) + 90.0) % 180.0 - 90.0


ESTIMATED: Final[tuple[str, ...]] = ("grasp", "release", "pour")


def twin_distribution(
    episodes: Sequence[Episode],
) -> dict[str, dict[str, tuple[tuple[float, float, float, float], tuple[float, float, float]]]]:
    """`world.layout.LILA_TWIN` from imported demonstrations: per task and placed object, the median
    (x m, y m, z m, yaw deg) of the demonstrations' twin placements and their spread (x, y m, yaw
    deg), the median absolute deviation from it (yaws modulo half a turn). Both come from the
    demonstrations whose own estimate of that object was accepted (`metadata.object_position_methods`
    grasp, release or pour; the pedestal's from the bowl's), not those that fell back to the median."""
    by_task: dict[str, list[tuple[dict[str, Placement], dict[str, str]]]] = {}
    for episode in episodes:
        if episode.metadata.get("kind", "task") == "task":
            recorded = episode.metadata.get("object_position_methods", {})
            methods = {str(k): str(v) for k, v in recorded.items()} if isinstance(recorded, dict) else {}
            by_task.setdefault(episode.intent, []).append((dict(demonstration_layout(episode).placements), methods))
    table: dict[str, dict[str, tuple[tuple[float, float, float, float], tuple[float, float, float]]]] = {}
    for task in sorted(by_task):
        table[task] = {}
        for name in PLACED_OBJECTS:
            if by_task[task][0][0][name].z < 0.0:
                continue  # parked: the task does not involve it
            source = "bowl" if name == "pedestal" else name
            estimated = [layout[name] for layout, methods in by_task[task] if methods.get(source) in ESTIMATED]
            placed = estimated or [layout[name] for layout, _ in by_task[task]]
            xyz = np.array([[p.x, p.y, p.z] for p in placed])
            yaws = np.array([p.yaw for p in placed])
            centre = np.median(xyz, axis=0)
            yaw_centre = yaws[0] + math.radians(float(np.median(_wrapped_half_turn_deg(yaws, yaws[0]))))
            spread_xy = np.median(np.abs(xyz[:, :2] - centre[:2]), axis=0)
            spread_yaw = float(np.median(np.abs(_wrapped_half_turn_deg(yaws, yaw_centre))))
            table[task][name] = (
                (
                    round(float(centre[0]), 3),
                    round(float(centre[1]), 3),
                    round(float(centre[2]), 3),
                    round(math.degrees(math.remainder(yaw_centre, math.tau)), 1),
                ),
                (round(float(spread_xy[0]), 3), round(float(spread_xy[1]), 3), round(spread_yaw, 1)),
            )
    return table


def estimate_errors(episodes: Sequence[Episode], condition: str = "nominal") -> dict[str, dict[str, dict[str, float | int]]]:
    """How far the twin placements estimated from generated demonstrations' tool paths land from
    their true layouts (seeded under `condition`): per task and object, the median and 90th
    percentile of the horizontal distance (m) and of the height error |z| (m) over the task
    demonstrations with a seed."""
    demos = [e for e in episodes if e.seed is not None and e.metadata.get("kind", "task") == "task"]
    estimates = estimated_object_positions(
        [e.intent for e in demos],
        [e.ee_position for e in demos],
        [e.ee_quat for e in demos],
        [e.gripper_command >= 0.5 for e in demos],
        demos[0].object_names if demos else (),
    )
    errors: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for episode, (positions, *_) in zip(demos, estimates, strict=True):
        assert episode.seed is not None
        truth = sample_layout(int(episode.seed), condition).placements
        for name, placement in twin_placements(
            episode.intent, positions[0], episode.object_names, episode.ee_position, episode.ee_quat
        ).items():
            true = truth[name]
            errors.setdefault((episode.intent, name), []).append(
                (math.hypot(placement.x - true.x, placement.y - true.y), abs(placement.z - true.z))
            )
    report: dict[str, dict[str, dict[str, float | int]]] = {}
    for (task, name), values in sorted(errors.items()):
        horizontal, vertical = np.array(values).T
        report.setdefault(task, {})[name] = {
            "demonstrations": len(values),
            "horizontal_median_m": round(float(np.median(horizontal)), 4),
            "horizontal_p90_m": round(float(np.percentile(horizontal, 90)), 4),
            "height_median_m": round(float(np.median(vertical)), 4),
            "height_p90_m": round(float(np.percentile(vertical, 90)), 4),
        }
    return report
