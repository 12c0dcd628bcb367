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
Under both conditions footprints (rotated rectangles, taken as their axis-aligned bounds) keep
at least `MIN_GAP_M` apart and every centre stays within `MAX_REACH_M` of the base; draws that
break either rule are redrawn from the same generator.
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

Condition = Literal["nominal", "shifted", "fixed"]
CONDITIONS: Final[tuple[str, ...]] = ("nominal", "shifted", "fixed")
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
    """Footprint centre (x, y) in the base frame (m) and yaw about +z (rad)."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Layout:
    """One seeded scene arrangement (read-only: `sample_layout` hands the same one out again)."""

    seed: int
    condition: str
    placements: Mapping[str, Placement]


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
def sample_layout(seed: int, condition: str = "nominal") -> Layout:
    """The layout `seed` determines under `condition` (one of `CONDITIONS`).

    Cached: rejection sampling takes up to a few hundred draws (~1 ms), and an evaluation builds
    the same few scenes for every method.
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; valid: {', '.join(CONDITIONS)}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if condition == "fixed":
        return _fixed_layout(seed)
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
