# Exercised by tests/test_study_design.py
"""The order in which a participant meets the conditions: a balanced Latin square, or seeded at random.

Balanced Latin square (Williams 1949). For k conditions numbered 0..k-1 the first row is
0, 1, k-1, 2, k-2, 3, ... and row r adds r to every entry modulo k. For even k these k rows are
balanced: every condition appears once in every position, and every ordered pair (a, b), a != b,
follows immediately once, so first-order carry-over effects cancel over k participants. For odd k
no single square does that; the k mirrored rows are appended (2k rows), after which every
condition appears twice in every position and every ordered pair follows twice. Participant i
takes row i mod rows (rows = k for even k, 2k for odd), so the design is balanced whenever the
number of participants is a multiple of the number of rows.

Random order. Participant i's order is `numpy.random.default_rng(SeedSequence([seed, 1, i]))
.permutation(k)`: a uniform permutation that the protocol seed and the participant's enrolment
index alone determine, so every order can be reproduced from the seed.
"""

from __future__ import annotations

from typing import Final

import numpy as np

ORDER_STREAM: Final[int] = 1
"""Distinguishes the order's random stream from the others drawn from the protocol seed (`schedule`)."""


def williams_rows(k: int) -> tuple[tuple[int, ...], ...]:
    """The rows of the balanced Latin square for `k` conditions (module docstring)."""
    if k < 1:
        raise ValueError(f"a Latin square needs at least one condition, got {k}")
    first = [0]
    low, high = 1, k - 1
    while len(first) < k:
        first.append(low)
        low += 1
        if len(first) < k:
            first.append(high)
            high -= 1
    rows = [tuple((entry + r) % k for entry in first) for r in range(k)]
    if k % 2 == 1 and k > 1:
        rows += [tuple(reversed(row)) for row in rows]
    return tuple(rows)


def random_order(k: int, seed: int, participant_index: int) -> tuple[int, ...]:
    """Participant `participant_index`'s seeded permutation of range(k) (module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, ORDER_STREAM, participant_index]))
    return tuple(int(v) for v in rng.permutation(k))


def condition_order(conditions: tuple[str, ...], scheme: str, seed: int, participant_index: int) -> tuple[str, ...]:
    """The conditions in the order participant `participant_index` (0-based enrolment) meets them."""
    if participant_index < 0:
        raise ValueError(f"participant indices start at 0, got {participant_index}")
    if scheme == "latin-square":
        rows = williams_rows(len(conditions))
        positions = rows[participant_index % len(rows)]
    elif scheme == "random":
        positions = random_order(len(conditions), seed, participant_index)
    else:
        raise ValueError(f"unknown order scheme {scheme!r}; use latin-square or random")
    return tuple(conditions[p] for p in positions)
