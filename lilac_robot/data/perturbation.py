# Exercised by tests/test_perturb.py
"""Perturbed demonstrations (DART for latent actions, after Laskey et al. 2017): the burst schedule.

With `perturb` = f > 0, the expert's executed motion is pushed off its path in short bursts:
while the expert is in a free-space phase (`PERTURB_PHASES`: nothing in or near the fingers can be
knocked over), a burst starts at each step between bursts with probability f / ((1 - f) L), L the
mean burst length in steps, lasts U(`PERTURB_BURST_S`) s and adds a constant twist n to the
expert's command,

    n = (s * u, 0, 0, w)      s ~ U(PERTURB_SPEED_M_S) m/s, u a uniform unit vector in R^3,
                              w ~ U(-PERTURB_YAW_RAD_S, PERTURB_YAW_RAD_S) rad/s about base z,

so on average a fraction f of the free-space steps are perturbed (bursts of mean L steps
separated by gaps of mean 1/p steps). The expert re-plans from every observation, so the steps
after a burst are its recovery from an off-path state: exactly the states a person steering a 2-D control space drifts into, which the unperturbed demonstrations
never visit. The burst steps themselves show the push, not the expert: their row indices are
stored as `metadata["perturbed_steps"]` ([[start, stop), ...]) and training leaves them out
(`models.samples`). Perturbation draws come from their own generator, so `perturb = 0` gives
exactly the unperturbed dataset.
"""

from __future__ import annotations

import numpy as np

PERTURB_PHASES: tuple[str, ...] = ("approach", "lift", "transport")
PERTURB_BURST_S: tuple[float, float] = (0.3, 0.8)
PERTURB_SPEED_M_S: tuple[float, float] = (0.04, 0.10)
PERTURB_YAW_RAD_S = 0.3


class Perturbation:
    """The burst schedule of the module docstring for one demonstration attempt."""

    def __init__(self, fraction: float, control_rate_hz: float, rng: np.random.Generator) -> None:
        mean_burst_steps = 0.5 * sum(PERTURB_BURST_S) * control_rate_hz
        self.start_probability = min(1.0, fraction / ((1.0 - fraction) * mean_burst_steps)) if fraction > 0 else 0.0
        self.control_rate_hz = control_rate_hz
        self.rng = rng
        self.remaining_steps = 0
        self.twist_base = np.zeros(6)
        self.bursts: list[list[int]] = []

    def twist(self, step: int, phase: str) -> np.ndarray | None:
        """The push (m/s, rad/s, base frame) to add at `step`, or None when there is none."""
        if self.remaining_steps == 0 and phase in PERTURB_PHASES and self.rng.random() < self.start_probability:
            self.remaining_steps = max(1, int(round(self.rng.uniform(*PERTURB_BURST_S) * self.control_rate_hz)))
            direction = self.rng.normal(size=3)
            direction /= max(float(np.linalg.norm(direction)), 1e-9)
            linear = self.rng.uniform(*PERTURB_SPEED_M_S) * direction
            self.twist_base = np.concatenate([linear, [0.0, 0.0, self.rng.uniform(-PERTURB_YAW_RAD_S, PERTURB_YAW_RAD_S)]])
            self.bursts.append([step, step])
        if self.remaining_steps == 0:
            return None
        self.remaining_steps -= 1
        self.bursts[-1][1] = step + 1
        return self.twist_base
