# Exercised by tests/test_study_design.py
"""Paired statistics for a within-subjects study with few participants.

Data: one value per participant and condition (n participants x k conditions, complete cases
only: a participant missing a condition is left out of that measure's tests).

Friedman test across the k >= 3 conditions (`scipy.stats.friedmanchisquare`, ties mid-ranked and
tie-corrected): with R_j the rank sum of condition j,

    chi2 = 12 / (n k (k + 1)) * sum_j R_j^2 - 3 n (k + 1)      (before the tie correction)
    p    = P(chi2_{k-1} >= chi2)                               (chi-square approximation)
    W    = chi2 / (n (k - 1))                                  Kendall's coefficient of concordance, 0..1

Wilcoxon signed-rank test for every pair of conditions (`scipy.stats.wilcoxon`, two-sided, zero
differences dropped, exact null distribution when there are no ties, else the normal
approximation). With d_i = a_i - b_i, the nonzero |d_i| ranked 1..m and W+ / W- the rank sums of
the positive / negative differences:

    statistic = min(W+, W-)
    r_rb      = (W+ - W-) / (W+ + W-)     matched-pairs rank-biserial correlation, -1..1
                                          (positive: the first condition of the pair is higher)

All differences zero: p = 1, r_rb = 0 (nothing to rank). The pairs' p-values are Holm-corrected
per measure (step-down: the i-th smallest of m p-values is multiplied by m - i + 1, then made
monotone and capped at 1). With k = 2 there is no Friedman test; the one pair is the test.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats


@dataclass(frozen=True)
class FriedmanResult:
    """The Friedman test over n participants and k conditions (module docstring)."""

    n: int
    k: int
    chi2: float
    p: float
    kendall_w: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class PairResult:
    """One Wilcoxon signed-rank pair (module docstring); `p_holm` is the Holm-corrected p."""

    a: str
    b: str
    n: int
    statistic: float
    p: float
    p_holm: float
    rank_biserial: float
    median_difference: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def friedman(values: np.ndarray) -> FriedmanResult:
    """The Friedman test of an (n, k) array, k >= 3 conditions and n >= 2 participants."""
    values = np.asarray(values, dtype=float)
    n, k = values.shape
    if k < 3 or n < 2:
        raise ValueError(f"the Friedman test needs at least 3 conditions and 2 participants, got {k} and {n}")
    if np.all(values == values[:, :1]):
        return FriedmanResult(n, k, 0.0, 1.0, 0.0)  # every participant rated all conditions alike
    chi2, p = scipy_stats.friedmanchisquare(*values.T)
    return FriedmanResult(n, k, float(chi2), float(p), float(chi2) / (n * (k - 1)))


def signed_rank_sums(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """(W+, W-) of the differences a - b, zero differences dropped, ties mid-ranked."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0, 0.0
    ranks = scipy_stats.rankdata(np.abs(d))
    return float(ranks[d > 0].sum()), float(ranks[d < 0].sum())


def wilcoxon_pair(a_name: str, b_name: str, a_values: Sequence[float] | np.ndarray, b_values: Sequence[float] | np.ndarray) -> PairResult:
    """The signed-rank test of paired samples `a`, `b` (p_holm left equal to p: `holm` sets it)."""
    a, b = np.asarray(a_values, dtype=float), np.asarray(b_values, dtype=float)
    w_plus, w_minus = signed_rank_sums(a, b)
    median = float(np.median(a - b)) if a.size else math.nan
    if w_plus + w_minus == 0:
        return PairResult(a_name, b_name, int(a.size), 0.0, 1.0, 1.0, 0.0, median)
    result = scipy_stats.wilcoxon(a, b, zero_method="wilcox", alternative="two-sided")
    p = float(result.pvalue)
    return PairResult(a_name, b_name, int(a.size), float(result.statistic), p, p, (w_plus - w_minus) / (w_plus + w_minus), median)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the input order (module docstring)."""
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted


def pairwise(conditions: Sequence[str], values: np.ndarray) -> list[PairResult]:
    """Wilcoxon signed-rank tests of every pair of columns of the (n, k) `values`, Holm-corrected."""
    values = np.asarray(values, dtype=float)
    pairs = [
        wilcoxon_pair(conditions[i], conditions[j], values[:, i], values[:, j])
        for i, j in itertools.combinations(range(len(conditions)), 2)
    ]
    adjusted = holm([pair.p for pair in pairs])
    return [PairResult(**(pair.to_json() | {"p_holm": p})) for pair, p in zip(pairs, adjusted)]


def compare_conditions(conditions: Sequence[str], values: np.ndarray) -> dict[str, Any]:
    """{"n", "friedman" (None for k < 3 or n < 2), "pairs"} of the (n, k) complete-case `values`."""
    values = np.asarray(values, dtype=float).reshape(-1, len(conditions))
    n, k = values.shape
    test = friedman(values).to_json() if k >= 3 and n >= 2 else None
    pairs = [pair.to_json() for pair in pairwise(conditions, values)] if n >= 1 else []
    return {"n": n, "friedman": test, "pairs": pairs}
