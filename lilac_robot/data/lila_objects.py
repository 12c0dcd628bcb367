# Exercised by tests/test_faults_files.py, tests/test_lila_import.py
"""Object positions for LILA demonstrations, estimated from where the gripper grasped, released and poured.

LILA recorded only the arm (joint positions, velocities, torques) and when the gripper toggled, not
where the objects were. We estimate them from the tool-centre-point (TCP) path, base frame, m:

- the carried object (banana, basket, bowl or cup) lies at the TCP where the gripper first
  closes (the grasp point); while the gripper stays closed it moves with the TCP; after the gripper
  opens it stays where it was released;
- the placing target (basket for the banana; tray for the basket and the bowl) lies at the TCP
  where the carried object is released; the bowl's pedestal lies at the bowl's grasp point;
- the pouring target (bowl, mug) lies at the TCP where the tool is tilted most (the pour point),
  if that tilt exceeds `MIN_POUR_TILT_RAD`;
- an estimate farther than `OUTLIER_DISTANCE_M` from the median of its task's estimates is dropped
  (it comes from a missing "<GRIP>" marker: a release point taken for a grasp point);
- every other object, and any of the above that is missing or dropped, takes the median of its
  task's estimates, or else the median over the other tasks (`fallback_positions`).

Error: each estimate is a point the gripper reached, not the object's centre: it is off by the
grasp offset (a few centimetres for the banana and cup, about a bowl radius for the bowl's lip,
the handle height for the basket) and a release or pour point lies above its target by the carried
object's height. docs/dataset-format.md reports the spread of the estimates over the import.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lilac_robot.world import rotations
from lilac_robot.world.tasks import TASK_SPECS

MIN_POUR_TILT_RAD = np.deg2rad(30.0)
OUTLIER_DISTANCE_M = 0.10

GRASP_SUPPORT: dict[str, str] = {"pick-cereal": "pedestal"}


@dataclass
class ObjectEstimate:
    """Static positions found in one demonstration, and the carried object's grasp/release steps."""

    static_positions: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (3,) m, base frame
    methods: dict[str, str] = field(default_factory=dict)  # name -> "grasp" | "release" | "pour"
    grasp_step: int | None = None
    release_step: int | None = None


def tool_tilt_rad(ee_quat_base: np.ndarray) -> np.ndarray:
    """(T,) angle (rad) between the tool's approach axis (TCP z) and its direction at step 0."""
    approach = rotations.batch(ee_quat_base).apply([0.0, 0.0, 1.0])
    return np.arccos(np.clip(approach @ approach[0], -1.0, 1.0))


def estimate_objects(task: str, ee_position_base: np.ndarray, ee_quat_base: np.ndarray, gripper_closed: np.ndarray) -> ObjectEstimate:
    """Grasp, release and pour points of one demonstration of `task` (see the module docstring)."""
    estimate = ObjectEstimate()
    closed = np.asarray(gripper_closed, dtype=bool)
    closing = np.flatnonzero(closed[1:] & ~closed[:-1]) + 1
    if closed[0]:
        closing = np.concatenate([[0], closing])
    if closing.size:
        grasp = int(closing[0])
        opening = np.flatnonzero(~closed[grasp:]) + grasp
        estimate.grasp_step = grasp
        estimate.release_step = int(opening[0]) if opening.size else None
        carried = TASK_SPECS[task].carried
        estimate.static_positions[carried] = ee_position_base[grasp].copy()
        estimate.methods[carried] = "grasp"
        if task in GRASP_SUPPORT:
            estimate.static_positions[GRASP_SUPPORT[task]] = ee_position_base[grasp].copy()
            estimate.methods[GRASP_SUPPORT[task]] = "grasp"
        if estimate.release_step is not None and not TASK_SPECS[task].pours:
            estimate.static_positions[TASK_SPECS[task].target] = ee_position_base[estimate.release_step].copy()
            estimate.methods[TASK_SPECS[task].target] = "release"
    if TASK_SPECS[task].pours:
        tilt = tool_tilt_rad(ee_quat_base)
        pour_step = int(np.argmax(tilt))
        if tilt[pour_step] >= MIN_POUR_TILT_RAD:
            estimate.static_positions[TASK_SPECS[task].target] = ee_position_base[pour_step].copy()
            estimate.methods[TASK_SPECS[task].target] = "pour"
    return estimate


def _median(points: list[np.ndarray]) -> np.ndarray:
    return np.median(np.stack(points), axis=0)


def reference_positions(tasks: list[str], estimates: list[ObjectEstimate]) -> dict[tuple[str, str], np.ndarray]:
    """{(task, object): median of that object's estimates over the task's demonstrations}."""
    grouped: dict[tuple[str, str], list[np.ndarray]] = {}
    for task, estimate in zip(tasks, estimates, strict=True):
        for name, position in estimate.static_positions.items():
            grouped.setdefault((task, name), []).append(position)
    return {key: _median(points) for key, points in grouped.items()}


def reject_outliers(task: str, estimate: ObjectEstimate, references: dict[tuple[str, str], np.ndarray]) -> ObjectEstimate:
    """A copy of `estimate` without positions farther than `OUTLIER_DISTANCE_M` from their task
    median. Such an estimate comes from a missing "<GRIP>" marker (a release taken for a grasp);
    if the carried object's grasp is rejected, it is not moved with the tool either."""
    kept = ObjectEstimate(grasp_step=estimate.grasp_step, release_step=estimate.release_step)
    for name, position in estimate.static_positions.items():
        if np.linalg.norm(position - references[(task, name)]) <= OUTLIER_DISTANCE_M:
            kept.static_positions[name] = position
            kept.methods[name] = estimate.methods[name]
    if TASK_SPECS[task].carried not in kept.static_positions:
        kept.grasp_step = kept.release_step = None
    return kept


def fallback_positions(
    task: str, references: dict[tuple[str, str], np.ndarray], object_names: tuple[str, ...]
) -> dict[str, tuple[np.ndarray, str]]:
    """Per object, the position used when a demonstration has no accepted estimate of it: the task's
    median ("task-median"), else the median over the other tasks' medians ("import-median"), else
    the median of every reference (an object no task ever touches)."""
    everything = _median(list(references.values())) if references else np.zeros(3)
    fallback: dict[str, tuple[np.ndarray, str]] = {}
    for name in object_names:
        if (task, name) in references:
            fallback[name] = (references[(task, name)], "task-median")
            continue
        others = [position for (_, other), position in references.items() if other == name]
        fallback[name] = (_median(others), "import-median") if others else (everything, "import-median")
    return fallback


def object_trajectories(
    task: str,
    estimate: ObjectEstimate,
    ee_position_base: np.ndarray,
    fallback: dict[str, tuple[np.ndarray, str]],
    object_names: tuple[str, ...],
) -> tuple[np.ndarray, dict[str, str]]:
    """(T, N, 3) object positions (m, base frame) for one demonstration, and how each was estimated.

    Static objects hold their estimate (or their `fallback`) for all T steps; the carried object
    follows the TCP from its grasp step until its release step and then stays where it was released.
    """
    num_steps = ee_position_base.shape[0]
    positions = np.zeros((num_steps, len(object_names), 3))
    methods: dict[str, str] = {}
    for index, name in enumerate(object_names):
        if name in estimate.static_positions:
            positions[:, index] = estimate.static_positions[name]
            methods[name] = estimate.methods[name]
        else:
            positions[:, index], methods[name] = fallback[name]
    carried = TASK_SPECS[task].carried
    if estimate.grasp_step is not None and carried in object_names:
        index = object_names.index(carried)
        end = estimate.release_step if estimate.release_step is not None else num_steps
        positions[estimate.grasp_step : end, index] = ee_position_base[estimate.grasp_step : end]
        if end < num_steps:  # released: it stays where the gripper opened
            positions[end:, index] = ee_position_base[end]
    return positions, methods


def estimated_object_positions(
    tasks: Sequence[str],
    ee_positions: Sequence[np.ndarray],
    ee_quats: Sequence[np.ndarray],
    gripper_closed: Sequence[np.ndarray],
    object_names: tuple[str, ...],
) -> list[tuple[np.ndarray, dict[str, str], ObjectEstimate, ObjectEstimate]]:
    """The whole estimation for a set of demonstrations (their tool paths, base frame, and gripper
    states): per demonstration the (T, N, 3) object positions, how each was found, and the raw and
    the accepted `ObjectEstimate` (outliers against the set's task medians dropped)."""
    raw = [estimate_objects(task, p, q, c) for task, p, q, c in zip(tasks, ee_positions, ee_quats, gripper_closed, strict=True)]
    references = reference_positions(list(tasks), raw)
    results = []
    for task, position, estimate in zip(tasks, ee_positions, raw, strict=True):
        accepted = reject_outliers(task, estimate, references)
        positions, methods = object_trajectories(task, accepted, position, fallback_positions(task, references, object_names), object_names)
        results.append((positions, methods, estimate, accepted))
    return results
