"""Normalisation statistics stored with every run (`normalization.json`).

States: s_n = (s - mean) / std per dimension, std floored at `STD_FLOOR` so a dimension that never
varied in training (a fixed pedestal) cannot blow up at run time.

Actions: a_n = a / scale per dimension, a *scale only*: no mean shift, so z = 0 gives exactly zero
motion after un-normalising (a = scale * a_n). The scale is the per-dimension root mean square
rms_j = sqrt(mean_t a_tj^2) (floored at 1e-3 max_j rms_j), times one common factor c chosen so
that 99 % of training actions have ||a_n|| <= 1: the joystick's range then covers the demonstrated
speeds (a unit basis vector at full deflection reproduces a 99th-percentile action).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from lilac_robot.errors import UserInputError

STD_FLOOR: Final[float] = 1e-2
ACTION_COVERAGE_PERCENTILE: Final[float] = 99.0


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
