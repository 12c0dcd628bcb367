"""The five tasks of the user study: physical success checks and failure causes from the sim state.

Call `task.reset(world)` at the start of an episode and `task.evaluate(world)` once per control
step: some failures are remembered between calls (a toppled pedestal stays a failure even if it
were stood up again). Each check reads only the MuJoCo state.

Success (all "resting" objects: not held by the grasp assist and slower than 0.03 m/s):

| task id            | success                                                                    |
| ------------------ | -------------------------------------------------------------------------- |
| pick-banana        | the banana rests inside the basket's walls, above its floor                |
| pick-fruit-basket  | the basket rests upright on the tray, its centre over the tray             |
| pick-cereal        | the bowl rests upright on the tray, centre over it; pedestal never toppled |
| pour-cereal        | >= 60% of the marbles were poured into the bowl and rest there             |
| pour-coffee        | >= 60% of the marbles were poured into the mug and rest there              |

A marble counts as *poured* into a container when its centre lies inside the container's interior
(container frame: radial distance < inner radius, 0 < height < rim height) AND outside the cup's
interior (the same test in the cup's frame): a cup full of marbles held over, or lowered into, the
target is not a pour. It *rests* there when its speed is below `MARBLE_RESTING_SPEED_M_S`.

Failure causes (`FAILURE_CAUSES`), the first one that happens is reported:

* `object-dropped`: the carried object fell off the table, or it was lifted (> 3 cm above its
  start) and now rests, released, somewhere that is not a success;
* `collision`: the arm or hand (not the fingers) touches the table or any object but the one
  the task carries (touching that is part of handling it: a palm pressing on the cup's rim while
  the fingers close; what such a touch does to it, a tip-over or a spill, is judged by the other
  causes), or an object the task does not involve has been pushed more than 5 cm from where it
  started;
* `pedestal-toppled`: (pick-cereal, pour-cereal) the pedestal tilted more than 30 degrees;
* `spilled`: (pour tasks) so many marbles lie low (centre < 3.8 cm above the table top) outside
  both the cup and the target that 60% can no longer be poured;
* `timeout`: the time limit (`Task.time_limit_s`) passed without success.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Final

import numpy as np

from lilac_robot.intents import TASK_IDS
from lilac_robot.world import objects, rotations
from lilac_robot.world.scene import World

FAILURE_CAUSES: Final[tuple[str, ...]] = ("object-dropped", "collision", "pedestal-toppled", "spilled", "timeout")
MARBLE_FRACTION_FOR_SUCCESS: Final[float] = 0.6
RESTING_SPEED_M_S: Final[float] = 0.03
# Frictionless marbles (see objects.add_marbles) keep sliding at 1-2 cm/s on a container's flat
# floor long after they landed; a falling or bouncing marble moves at > 0.3 m/s.
MARBLE_RESTING_SPEED_M_S: Final[float] = 0.05
LIFTED_M: Final[float] = 0.03
PUSHED_M: Final[float] = 0.05
TOPPLED_RAD: Final[float] = math.radians(30.0)
UPRIGHT_RAD: Final[float] = math.radians(20.0)
OFF_TABLE_Z_M: Final[float] = -0.05


@dataclass(frozen=True)
class TaskStatus:
    """Outcome so far: `success` once the goal holds; `failure_cause` one of `FAILURE_CAUSES`."""

    success: bool
    failure_cause: str | None = None

    @property
    def done(self) -> bool:
        return self.success or self.failure_cause is not None


def _to_local(world: World, name: str, point: np.ndarray) -> np.ndarray:
    """`point` (base frame) expressed in the frame of object `name`."""
    position, quat = world.object_pose(name)
    return rotations.matrix(quat).T @ (point - position)


def tilt_rad(world: World, name: str) -> float:
    """Angle between the object's z axis and base +z, rad: acos(R_zz) = acos(1 - 2 (x^2 + y^2))."""
    _, x, y, _ = world.object_quat(name)
    return math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (x * x + y * y))))


def is_resting(world: World, name: str) -> bool:
    return world.grasp.held_object != name and world.object_linear_speed(name) < RESTING_SPEED_M_S


def banana_in_basket(world: World) -> bool:
    local = _to_local(world, "basket", world.object_pose("banana")[0])
    half_x, half_y, height = objects.BASKET_SIZE_M[0] / 2, objects.BASKET_SIZE_M[1] / 2, objects.BASKET_SIZE_M[2]
    inside = abs(local[0]) < half_x and abs(local[1]) < half_y and -0.005 < local[2] < height
    return inside and is_resting(world, "banana")


def resting_on_tray(world: World, name: str) -> bool:
    """Upright, centre over the tray, bottom within 2 cm of the tray top, at rest."""
    local = _to_local(world, "tray", world.object_pose(name)[0])
    half_x, half_y, top = objects.TRAY_SIZE_M[0] / 2, objects.TRAY_SIZE_M[1] / 2, objects.TRAY_SIZE_M[2]
    on_top = abs(local[0]) < half_x and abs(local[1]) < half_y and -0.005 < local[2] - top < 0.02
    return on_top and tilt_rad(world, name) < UPRIGHT_RAD and is_resting(world, name)


def marbles_inside(world: World, container: str, shape: objects.ContainerShape) -> np.ndarray:
    """(NUM_MARBLES,) mask: centre inside `container`'s interior cylinder (radius < inner radius,
    0 < local z < rim height, in the container's own frame, whatever its pose)."""
    position, quat = world.object_pose(container)
    px, py, pz = position.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotations.matrix(quat).tolist()
    radius_squared, height = shape.inner_radius**2, shape.height
    inside = []
    # Eight marbles: plain floats cost a fraction of the numpy calls a vectorised test needs.
    for x, y, z in world.marble_positions().tolist():
        dx, dy, dz = x - px, y - py, z - pz
        local_x = r00 * dx + r10 * dy + r20 * dz  # local = R^T (marble - container)
        local_y = r01 * dx + r11 * dy + r21 * dz
        local_z = r02 * dx + r12 * dy + r22 * dz
        inside.append(local_x * local_x + local_y * local_y < radius_squared and 0.0 < local_z < height)
    return np.array(inside)


def marbles_poured(world: World, target: str, shape: objects.ContainerShape) -> np.ndarray:
    """(NUM_MARBLES,) mask: inside `target`'s interior and not inside the cup's."""
    return marbles_inside(world, target, shape) & ~marbles_inside(world, "cup", objects.CUP)


def poured_and_resting(world: World, target: str, shape: objects.ContainerShape) -> bool:
    """At least `MARBLE_FRACTION_FOR_SUCCESS` of the marbles were poured into `target` and rest there.

    The masks are evaluated from the cheapest exit on (too few inside the target is the usual
    answer while the cup is carried); the result is the full test's.
    """
    counted = marbles_inside(world, target, shape)
    if counted.mean() < MARBLE_FRACTION_FOR_SUCCESS:
        return False
    counted &= world.marble_speeds() < MARBLE_RESTING_SPEED_M_S
    if counted.mean() < MARBLE_FRACTION_FOR_SUCCESS:
        return False
    counted &= ~marbles_inside(world, "cup", objects.CUP)
    return bool(counted.mean() >= MARBLE_FRACTION_FOR_SUCCESS)


@dataclass(frozen=True)
class TaskSpec:
    """What distinguishes one task: its carried object, where it goes, the objects it may move, its goal.

    Attributes:
        carried: the object the gripper carries (for a pour task the cup, the tool).
        target: where the carried object goes: the object it is released on or in (pick tasks),
            or the container poured into (pour tasks, also `target_container`).
        involved: the objects the task may move; pushing any other is a collision.
        target_container: (name, shape) of the container a pour task pours into; None for picks.
        watches_pedestal: a toppled pedestal fails the task.
    """

    task_id: str
    carried: str
    target: str
    involved: tuple[str, ...]
    time_limit_s: float
    success: Callable[[World], bool]
    target_container: tuple[str, objects.ContainerShape] | None = None
    watches_pedestal: bool = False

    def __post_init__(self) -> None:
        if self.target_container is not None and self.target_container[0] != self.target:
            raise ValueError(f"{self.task_id}: target_container {self.target_container[0]!r} is not the target {self.target!r}")

    @property
    def pours(self) -> bool:
        """A pour task (the carried cup's marbles go into `target_container`)."""
        return self.target_container is not None


# 60 s for every task: the oracle driving end-effector modes takes up to ~30 s (the basket), a
# noisier, slower study participant longer; simulated users give up on stalled trials before it.
TASK_SPECS: Final[dict[str, TaskSpec]] = {
    spec.task_id: spec
    for spec in (
        TaskSpec("pick-banana", "banana", "basket", ("banana", "basket"), 60.0, banana_in_basket),
        TaskSpec("pick-fruit-basket", "basket", "tray", ("basket", "tray"), 60.0, lambda w: resting_on_tray(w, "basket")),
        TaskSpec(
            "pick-cereal", "bowl", "tray", ("bowl", "pedestal", "tray"), 60.0, lambda w: resting_on_tray(w, "bowl"), watches_pedestal=True
        ),
        TaskSpec(
            "pour-cereal",
            "cup",
            "bowl",
            ("cup", "bowl"),
            60.0,
            lambda w: poured_and_resting(w, "bowl", objects.BOWL),
            target_container=("bowl", objects.BOWL),
            watches_pedestal=True,
        ),
        TaskSpec(
            "pour-coffee",
            "cup",
            "mug",
            ("cup", "mug"),
            60.0,
            lambda w: poured_and_resting(w, "mug", objects.MUG),
            target_container=("mug", objects.MUG),
        ),
    )
}

POUR_TASK_IDS: Final[tuple[str, ...]] = tuple(task for task, spec in TASK_SPECS.items() if spec.pours)


class Task:
    """One task's checks over an episode; see the module docstring."""

    def __init__(self, spec: TaskSpec):
        self.spec = spec
        self.task_id = spec.task_id
        self.time_limit_s = spec.time_limit_s
        self.status = TaskStatus(success=False)
        self._start_time_s = 0.0
        # Per-step checks read positions as Python floats: a few numpy calls on (7, 3) arrays cost
        # more than the arithmetic itself.
        self._start_positions: list[list[float]] = [[0.0, 0.0, 0.0]] * len(objects.TRACKED_OBJECTS)  # TRACKED_OBJECTS order
        self._carried_index = objects.TRACKED_OBJECTS.index(spec.carried)
        self._uninvolved = [i for i, name in enumerate(objects.TRACKED_OBJECTS) if name not in spec.involved]
        self._carried_lifted = False

    def reset(self, world: World) -> None:
        self._start_time_s = world.time_s
        self._start_positions = world.tracked_object_positions().tolist()
        self._carried_lifted = False
        self.status = TaskStatus(success=False)

    def elapsed_s(self, world: World) -> float:
        return world.time_s - self._start_time_s

    def evaluate(self, world: World) -> TaskStatus:
        """Update and return the status; a failure, once found, is kept."""
        if self.status.failure_cause is not None:
            return self.status
        success = self.spec.success(world)
        cause = None if success else self._failure_cause(world)
        self.status = TaskStatus(success=bool(success), failure_cause=cause)
        return self.status

    def _failure_cause(self, world: World) -> str | None:
        carried = self.spec.carried
        positions = world.tracked_object_positions().tolist()
        height = positions[self._carried_index][2]
        lifted_height = self._start_positions[self._carried_index][2] + LIFTED_M
        if height > lifted_height:
            self._carried_lifted = True
        if height < OFF_TABLE_Z_M or (self._carried_lifted and height < lifted_height and is_resting(world, carried)):
            return "object-dropped"
        if any(other != carried for _, other in world.arm_contacts()):
            return "collision"
        for i in self._uninvolved:
            (x, y, z), (x0, y0, z0) = positions[i], self._start_positions[i]
            if (x - x0) ** 2 + (y - y0) ** 2 + (z - z0) ** 2 > PUSHED_M**2:
                return "collision"
        if self.spec.watches_pedestal and tilt_rad(world, "pedestal") > TOPPLED_RAD:
            return "pedestal-toppled"
        if self.spec.target_container is not None and self._spilled(world):
            return "spilled"
        if self.elapsed_s(world) > self.time_limit_s:
            return "timeout"
        return None

    def _spilled(self, world: World) -> bool:
        airborne = world.marble_positions()[:, 2] > LIFTED_M + objects.MARBLE_RADIUS_M
        if np.count_nonzero(airborne) >= MARBLE_FRACTION_FOR_SUCCESS * objects.NUM_MARBLES:  # enough could still land in the target
            return False
        assert self.spec.target_container is not None, "only pour tasks can spill"
        name, shape = self.spec.target_container
        retained = marbles_inside(world, name, shape) | marbles_inside(world, "cup", objects.CUP)  # poured or in the cup
        could_still_succeed = (retained | airborne).mean()
        return could_still_succeed < MARBLE_FRACTION_FOR_SUCCESS


def make_task(task_id: str) -> Task:
    """The `Task` for one of `intents.TASK_IDS`."""
    if task_id not in TASK_SPECS:
        raise KeyError(f"unknown task id {task_id!r}; valid: {', '.join(TASK_IDS)}")
    return Task(TASK_SPECS[task_id])
