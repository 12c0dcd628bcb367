"""Per-episode and per-group measures of an evaluation, with their exact definitions and units.

Success rate and its interval
    p_hat = k / n over n episodes with k successes. The 95 % interval is Wilson's score interval
    (z = 1.96):  centre = (p_hat + z^2 / 2n) / (1 + z^2 / n),
                 half   = z / (1 + z^2 / n) * sqrt(p_hat (1 - p_hat) / n + z^2 / 4n^2).
    Unlike the normal approximation it stays inside [0, 1] and is not degenerate at k = 0 or k = n.

Input jerk (the paper's Fig. 4 measure: "2nd derivative of input velocity")
    The joystick position z_t in [-1, 1]^2 (unitless deflection) is sampled once per control step,
    dt = 1 / control_rate_hz seconds. Input velocity v = dz/dt (1/s); its second derivative is the
    third derivative of z, estimated with the third forward difference
        j_t = (z_{t+3} - 3 z_{t+2} + 3 z_{t+1} - z_t) / dt^3            (deflection / s^3).
    The episode's input jerk is the mean Euclidean norm (1/T-3) * sum_t ||j_t||. An episode with
    fewer than 4 samples has no measurable jerk and scores 0.

End-effector path length
    L = sum_t ||p_{t+1} - p_t|| over the tool-centre-point positions p_t (base frame), metres.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence

import numpy as np

WILSON_Z_95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = WILSON_Z_95) -> tuple[float, float]:
    """Wilson score interval (lower, upper) for k = `successes` out of `n` (see module docstring).

    With n = 0 nothing is known and the interval is the whole of [0, 1].
    """
    if n < 0 or successes < 0 or successes > n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p_hat = successes / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p_hat + z2 / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p_hat * (1 - p_hat) / n + z2 / (4 * n * n))
    # The bounds are exactly 0 at k = 0 and exactly 1 at k = n; rounding must not move them.
    lower = 0.0 if successes == 0 else max(0.0, centre - half)
    upper = 1.0 if successes == n else min(1.0, centre + half)
    return lower, upper


def input_jerk(z_inputs: np.ndarray, control_rate_hz: float) -> float:
    """Mean norm of the third time derivative of the joystick position, deflection / s^3.

    `z_inputs` is (T, 2): the z sent at each control step. See the module docstring.
    """
    z_inputs = np.asarray(z_inputs, dtype=float)
    if z_inputs.ndim != 2:
        raise ValueError(f"z_inputs must be (T, k), got shape {z_inputs.shape}")
    if control_rate_hz <= 0:
        raise ValueError(f"control_rate_hz must be positive, got {control_rate_hz}")
    if z_inputs.shape[0] < 4:
        return 0.0
    third_difference = np.diff(z_inputs, n=3, axis=0)
    jerk = third_difference * control_rate_hz**3
    return float(np.linalg.norm(jerk, axis=1).mean())


def path_length(positions: np.ndarray) -> float:
    """Length of the polyline through `positions` (T, 3), metres."""
    positions = np.asarray(positions, dtype=float)
    if positions.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())


def count_rising_edges(flags: Sequence[bool] | np.ndarray) -> int:
    """How many times a boolean signal switches from False to True (a leading True counts once)."""
    flags = np.asarray(flags, dtype=bool)
    if flags.size == 0:
        return 0
    return int(flags[0]) + int(np.count_nonzero(flags[1:] & ~flags[:-1]))


def mean_or_none(values: Iterable[float]) -> float | None:
    """Arithmetic mean, or None for an empty collection (so JSON shows 'no data', not a fake 0)."""
    values = [float(v) for v in values]
    return float(np.mean(values)) if values else None


def failures_by_cause(causes: Iterable[str | None]) -> dict[str, int]:
    """Count failure causes of unsuccessful episodes (None = success, not counted), sorted by name."""
    counts = Counter(cause for cause in causes if cause is not None)
    return dict(sorted(counts.items()))
