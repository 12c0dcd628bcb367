# Exercised by tests/test_faults_files.py, tests/test_train.py
"""Normalisation statistics stored with every run (`normalization.json`).

States: s_n = (s - mean) / std per dimension, std floored at `STD_FLOOR` so a dimension that never
varied in training (a fixed pedestal) cannot blow up at run time.

Actions: a_n = a / scale per dimension, a *scale only*: no mean shift, so z = 0 gives exactly zero
motion after un-normalising (a = scale * a_n). The scale is the per-dimension root mean square
rms_j = sqrt(mean_t a_tj^2) (floored at 1e-3 max_j rms_j), times one common factor c chosen so
that 99 % of training actions have ||a_n|| <= 1: the joystick's range then covers the demonstrated
speeds (a unit basis vector at full deflection reproduces a 99th-percentile action).

`check` refuses statistics no training on real data produces: non-finite values, a state std
below `STD_FLOOR`, and an action scale that is not positive or whose full deflection would ask for
more than `MAX_SCALE_SPEED` (scale x control rate, m/s or rad/s) in one dimension.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from lilac_robot.errors import UserInputError

STD_FLOOR: Final[float] = 1e-2
ACTION_COVERAGE_PERCENTILE: Final[float] = 99.0
MAX_SCALE_SPEED: Final[float] = 1000.0


@dataclass(frozen=True)
class Normalization:
    """Per-dimension state mean/std and action scale (float64 arrays)."""

    state_mean: np.ndarray  # (D,)
    state_std: np.ndarray  # (D,)
    action_scale: np.ndarray  # (d,)

    @classmethod
    def fit(cls, states: np.ndarray, actions: np.ndarray) -> Normalization:
        """Statistics of (N, D) training states and (N, d) training actions."""
        states = np.asarray(states, dtype=float)
        actions = np.asarray(actions, dtype=float)
        rms = np.sqrt(np.mean(actions**2, axis=0))
        if not np.any(rms > 0):
            return cls(states.mean(axis=0), np.maximum(states.std(axis=0), STD_FLOOR), np.ones(actions.shape[1]))
        rms = np.maximum(rms, 1e-3 * rms.max())
        coverage = float(np.percentile(np.linalg.norm(actions / rms, axis=1), ACTION_COVERAGE_PERCENTILE))
        return cls(states.mean(axis=0), np.maximum(states.std(axis=0), STD_FLOOR), rms * max(coverage, 1e-12))

    def states(self, states: np.ndarray) -> np.ndarray:
        """Normalised states (s - mean) / std."""
        return (np.asarray(states, dtype=float) - self.state_mean) / self.state_std

    def actions(self, actions: np.ndarray) -> np.ndarray:
        """Normalised actions a / scale."""
        return np.asarray(actions, dtype=float) / self.action_scale

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict of plain lists."""
        return {"state_mean": self.state_mean.tolist(), "state_std": self.state_std.tolist(), "action_scale": self.action_scale.tolist()}

    def check(self, where: str, control_rate_hz: float) -> None:
        """`UserInputError` naming `where` and the field unless the statistics are usable (module docstring)."""
        for name in ("state_mean", "state_std", "action_scale"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise UserInputError(f"{where}: {name} holds non-finite values; retrain the run on valid data")
        if np.any(self.state_std < STD_FLOOR):
            raise UserInputError(
                f"{where}: state_std holds {self.state_std.min():g}, below the floor {STD_FLOOR:g} training uses; retrain the run"
            )
        speeds = self.action_scale * control_rate_hz
        if np.any(self.action_scale <= 0) or np.any(speeds > MAX_SCALE_SPEED):
            worst = float(self.action_scale.min() if np.any(self.action_scale <= 0) else self.action_scale.max())
            raise UserInputError(
                f"{where}: action_scale holds {worst:g}, outside (0, {MAX_SCALE_SPEED / control_rate_hz:g}] per step "
                f"(a full deflection beyond {MAX_SCALE_SPEED:g} m/s or rad/s); retrain the run on valid data"
            )

    @classmethod
    def from_json(cls, value: dict[str, Any], state_dim: int, action_dim: int) -> Normalization:
        """Parse `to_json` output and check its shapes; one sentence on mismatch."""
        try:
            result = cls(*(np.asarray(value[k], dtype=float) for k in ("state_mean", "state_std", "action_scale")))
        except (KeyError, TypeError, ValueError) as error:
            raise UserInputError(f"the run's normalisation statistics are damaged ({error}); retrain the run") from None
        if result.state_mean.shape != (state_dim,) or result.state_std.shape != (state_dim,) or result.action_scale.shape != (action_dim,):
            raise UserInputError(
                f"the run's normalisation statistics have shapes {result.state_mean.shape}/{result.action_scale.shape}, "
                f"but its config says state {state_dim} and action {action_dim}; retrain the run"
            )
        return result
