# Exercised by tests/test_world_scene.py
"""Seeded object placements: the documented ranges, and the `nominal` / `shifted` conditions.

A layout gives each placed object a footprint centre (x, y) on the table (base frame, m) and a
yaw about +z (rad). The bowl stands centred on the pedestal and the marbles start inside the
cup, so neither is placed on its own. `numpy.random.default_rng(seed)` drives every draw, so a
seed fully determines a layout (and with it the whole scene).

Nominal ranges (uniform; yaw relative to the object's own x axis, see `objects.py`):

| object            | x (m)         | y (m)          | yaw (deg)  |
| ----------------- | ------------- | -------------- | ---------- |
| banana            | 0.33 .. 0.43  | 0.02 .. 0.09   | -40 .. 40  |
| basket            | 0.46 .. 0.54  | 0.31 .. 0.36   | -15 .. 15  |
| pedestal (+ bowl) | 0.60 .. 0.66  | 0.00 .. 0.08   | 0          |
| cup (+ marbles)   | 0.35 .. 0.42  | -0.18 .. -0.13 | 0          |
| mug               | 0.58 .. 0.64  | -0.16 .. -0.11 | -30 .. 30  |
| tray              | 0.46 .. 0.54  | -0.43 .. -0.39 | -10 .. 10  |

The nominal ranges keep the open hand (0.2 m long across its closing direction) clear of tall
neighbours while it grasps: every object taller than the banana lies > 0.11 m from it.

`shifted` moves every object's centre 0.05 .. 0.10 m outside its nominal x or y range (one axis,
side and distance drawn per object) to test generalisation beyond the training distribution.

`fixed` is the setting of the LILA and LILAC studies: one arrangement for demonstrations and
evaluation alike (the nominal layout of `FIXED_LAYOUT_SEED`), which a person puts back between
trials only roughly: each seed moves every object by up to `FIXED_JITTER_M` in x and y and turns
those with a yaw range by up to `FIXED_JITTER_YAW_DEG`.
Under these conditions footprints (rotated rectangles, taken as their axis-aligned bounds) keep
at least `MIN_GAP_M` apart and every centre stays within `MAX_REACH_M` of the base; draws that
break either rule are redrawn from the same generator.

`lila` is the twin of the public LILA demonstrations' workspace, one arrangement per task (LILA
recorded each task in its own): `sample_layout(seed, "lila", task)` draws each of the task's
objects uniformly within +-spread of its median over the imported demonstrations (`LILA_TWIN`;
`data/lila_twin.py` derives both from the import and documents their error), raised to the
height the demonstrations grasped it at (`Placement.z`; a stand fills the space below). Objects
the task does not involve are parked on the floor behind the robot (`PARKING_SPOTS_M`), out of
reach. `twin_layout(task, placements)` is the layout of one demonstration. Twin layouts are
taken as the demonstrations give them: no gap or reach rule is applied.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final, Literal

import numpy as np

from lilac_robot.world.objects import FOOTPRINT_HALF_M

Condition = Literal["nominal", "shifted", "fixed", "lila"]
CONDITIONS: Final[tuple[str, ...]] = ("nominal", "shifted", "fixed", "lila")
FIXED_LAYOUT_SEED: Final[int] = 0
FIXED_JITTER_M: Final[float] = 0.01
FIXED_JITTER_YAW_DEG: Final[float] = 3.0

PLACED_OBJECTS: Final[tuple[str, ...]] = ("banana", "basket", "pedestal", "cup", "mug", "tray")

# name -> ((x_lo, x_hi), (y_lo, y_hi), (yaw_lo_deg, yaw_hi_deg))
NOMINAL_RANGES: Final[dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]]] = {
    "banana": ((0.33, 0.43), (0.02, 0.09), (-40.0, 40.0)),
    "basket": ((0.46, 0.54), (0.31, 0.36), (-15.0, 15.0)),
    "pedestal": ((0.60, 0.66), (0.00, 0.08), (0.0, 0.0)),
    "cup": ((0.35, 0.42), (-0.18, -0.13), (0.0, 0.0)),
    "mug": ((0.58, 0.64), (-0.16, -0.11), (-30.0, 30.0)),
    "tray": ((0.46, 0.54), (-0.43, -0.39), (-10.0, 10.0)),
}
SHIFT_RANGE_M: Final[tuple[float, float]] = (0.05, 0.10)
MIN_GAP_M: Final[float] = 0.02
MAX_REACH_M: Final[float] = 0.75
MIN_FORWARD_M: Final[float] = 0.25
MAX_DRAWS: Final[int] = 10_000


@dataclass(frozen=True)
class Placement:
    """Footprint centre (x, y) in the base frame (m), yaw about +z (rad), and the height of the
    object's bottom above the table top (m): 0 on the table, > 0 on a stand, `PARKED_Z_M` parked."""

    x: float
    y: float
    yaw: float
    z: float = 0.0


@dataclass(frozen=True)
class Layout:
    """One seeded scene arrangement (read-only: `sample_layout` hands the same one out again);
    `task` is set for `lila` layouts, which differ per task."""

    seed: int
    condition: str
    placements: Mapping[str, Placement]
    task: str | None = None


PARKED_Z_M: Final[float] = -0.75
"""The floor's top, m: where a twin layout parks the objects its task does not involve."""
PARKING_SPOTS_M: Final[dict[str, tuple[float, float]]] = {
    "banana": (-0.5, -0.6),
    "basket": (-0.5, -0.3),
    "pedestal": (-0.5, 0.0),
    "cup": (-0.5, 0.2),
    "mug": (-0.5, 0.4),
    "tray": (-0.9, 0.0),
}
"""Footprint centres (x, y), m, on the floor behind the table (which ends 0.15 m behind the base)."""

# task -> object -> ((x m, y m, z m, yaw deg) median over the imported demonstrations, (x, y m, yaw deg) spread):
# `data/lila_twin.py` (`twin_distribution`) computes them from `lilac data import-lila`; a test
# checks these numbers against the import.
LILA_TWIN: Final[dict[str, dict[str, tuple[tuple[float, float, float, float], tuple[float, float, float]]]]] = {
    "pick-banana": {
        "banana": ((0.495, 0.298, 0.215, -3.0), (0.003, 0.004, 4.3)),
        "basket": ((0.599, 0.002, 0.199, 0.0), (0.013, 0.006, 0.0)),
    },
    "pick-cereal": {
        "pedestal": ((0.592, -0.154, 0.233, 0.0), (0.005, 0.015, 0.0)),
        "tray": ((0.27, -0.04, 0.0, 0.0), (0.007, 0.007, 0.0)),
    },
    "pick-fruit-basket": {
        "basket": ((0.735, -0.175, 0.22, 111.8), (0.015, 0.008, 6.4)),
        "tray": ((0.36, -0.268, 0.003, 0.0), (0.015, 0.006, 0.0)),
    },
    "pour-cereal": {
        "cup": ((0.547, 0.158, 0.187, 0.0), (0.006, 0.005, 0.0)),
        "pedestal": ((0.281, -0.183, 0.0, 0.0), (0.011, 0.007, 0.0)),
    },
    "pour-coffee": {
        "cup": ((0.544, 0.159, 0.182, 0.0), (0.003, 0.003, 0.0)),
        "mug": ((0.363, -0.321, 0.039, 0.0), (0.009, 0.008, 0.0)),
    },
}


def _footprint_bounds(name: str, placement: Placement) -> tuple[float, float, float, float]:
    """Axis-aligned bounds (x_lo, x_hi, y_lo, y_hi) of the rotated footprint rectangle."""
    if name == "pedestal":  # the bowl on top is the widest part
        hx = hy = FOOTPRINT_HALF_M["bowl"][0]
    else:
        hx, hy = FOOTPRINT_HALF_M[name]
    c, s = abs(math.cos(placement.yaw)), abs(math.sin(placement.yaw))
    ex, ey = c * hx + s * hy, s * hx + c * hy
    return placement.x - ex, placement.x + ex, placement.y - ey, placement.y + ey


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return not (a[1] + MIN_GAP_M <= b[0] or b[1] + MIN_GAP_M <= a[0] or a[3] + MIN_GAP_M <= b[2] or b[3] + MIN_GAP_M <= a[2])


def _draw(rng: np.random.Generator, name: str, condition: str) -> Placement:
    (x_lo, x_hi), (y_lo, y_hi), (yaw_lo, yaw_hi) = NOMINAL_RANGES[name]
    x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
    if condition == "shifted":
        distance = rng.uniform(*SHIFT_RANGE_M)
        axis, side = rng.integers(2), rng.integers(2)
        if axis == 0:
            x = x_hi + distance if side else x_lo - distance
        else:
            y = y_hi + distance if side else y_lo - distance
    yaw = math.radians(rng.uniform(yaw_lo, yaw_hi))
    return Placement(float(x), float(y), float(yaw))


def _valid(placements: dict[str, Placement]) -> bool:
    for p in placements.values():
        if math.hypot(p.x, p.y) > MAX_REACH_M or p.x < MIN_FORWARD_M:
            return False
    bounds = [_footprint_bounds(n, p) for n, p in placements.items()]
    return not any(_overlap(bounds[i], bounds[j]) for i in range(len(bounds)) for j in range(i + 1, len(bounds)))


@functools.lru_cache(maxsize=1024)
def sample_layout(seed: int, condition: str = "nominal", task: str | None = None) -> Layout:
    """The layout `seed` determines under `condition` (one of `CONDITIONS`); `lila` needs the
    `task` (its arrangement differs per task), the other conditions ignore it.

    Cached: rejection sampling takes up to a few hundred draws (~1 ms), and an evaluation builds
    the same few scenes for every method.
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; valid: {', '.join(CONDITIONS)}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if condition == "fixed":
        return _fixed_layout(seed)
    if condition == "lila":
        return _lila_layout(seed, task)
    rng = np.random.default_rng(seed)
    for _ in range(MAX_DRAWS):
        placements = {name: _draw(rng, name, condition) for name in PLACED_OBJECTS}
        if _valid(placements):
            return Layout(seed=seed, condition=condition, placements=MappingProxyType(placements))
    raise RuntimeError(f"no valid {condition} layout for seed {seed} after {MAX_DRAWS} draws")


def _fixed_layout(seed: int) -> Layout:
    """The fixed arrangement, put back roughly for trial `seed` (module docstring)."""
    arrangement = sample_layout(FIXED_LAYOUT_SEED, "nominal").placements
    rng = np.random.default_rng([FIXED_LAYOUT_SEED, seed])
    for _ in range(MAX_DRAWS):
        placements = {}
        for name, placement in arrangement.items():
            dx, dy = rng.uniform(-FIXED_JITTER_M, FIXED_JITTER_M, size=2)
            turns = NOMINAL_RANGES[name][2][0] != NOMINAL_RANGES[name][2][1]
            dyaw = math.radians(rng.uniform(-FIXED_JITTER_YAW_DEG, FIXED_JITTER_YAW_DEG)) if turns else 0.0
            placements[name] = Placement(placement.x + float(dx), placement.y + float(dy), placement.yaw + dyaw)
        if _valid(placements):
            return Layout(seed=seed, condition="fixed", placements=MappingProxyType(placements))
    raise RuntimeError(f"no valid fixed layout for seed {seed} after {MAX_DRAWS} draws")


def twin_layout(task: str, placements: Mapping[str, Placement], seed: int = 0) -> Layout:
    """The `lila` layout with `placements` for the task's objects and every other object parked."""
    unknown = set(placements) - set(PLACED_OBJECTS)
    if unknown:
        raise ValueError(f"unknown placed objects {sorted(unknown)}; valid: {', '.join(PLACED_OBJECTS)}")
    full = {name: placements.get(name, Placement(*PARKING_SPOTS_M[name], 0.0, PARKED_Z_M)) for name in PLACED_OBJECTS}
    return Layout(seed=seed, condition="lila", placements=MappingProxyType(full), task=task)


def _lila_layout(seed: int, task: str | None) -> Layout:
    """The twin arrangement of `task`, each object drawn within +-spread of its median (module docstring)."""
    if task not in LILA_TWIN:
        raise ValueError(f"the lila condition needs one of the tasks {', '.join(LILA_TWIN)}, got {task!r}")
    rng = np.random.default_rng([seed, sorted(LILA_TWIN).index(task)])
    placements = {}
    for name, ((x, y, z, yaw_deg), (spread_x, spread_y, spread_yaw_deg)) in LILA_TWIN[task].items():
        dx, dy, dyaw = rng.uniform(-1.0, 1.0, size=3) * (spread_x, spread_y, spread_yaw_deg)
        placements[name] = Placement(x + float(dx), y + float(dy), math.radians(yaw_deg + float(dyaw)), z)
    return twin_layout(task, placements, seed)
