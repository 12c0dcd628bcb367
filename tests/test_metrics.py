"""Metrics on small hand-computed cases."""

import math

import numpy as np
import pytest

from lilac_robot.evaluation.metrics import (
    count_rising_edges,
    failures_by_cause,
    input_jerk,
    mean_or_none,
    path_length,
    wilson_interval,
)


def test_wilson_interval_matches_hand_computation():
    # k = 8, n = 10, z = 1.96: centre = (0.8 + 0.19208) / 1.38416 = 0.716738...,
    # half = 1.96 / 1.38416 * sqrt(0.016 + 0.0096040) = 0.226638...
    lower, upper = wilson_interval(8, 10, z=1.96)
    assert lower == pytest.approx(0.4901, abs=1e-4)
    assert upper == pytest.approx(0.9433, abs=1e-4)


def test_wilson_interval_edges_stay_informative_and_inside_unit_interval():
    lower, upper = wilson_interval(0, 20)
    assert lower == 0.0 and 0.1 < upper < 0.2  # 0/20 is not "certainly 0"
    lower, upper = wilson_interval(20, 20)
    assert upper == pytest.approx(1.0) and 0.8 < lower < 0.9
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for n in (5, 7, 10, 15, 50):  # exact ends, whatever the rounding
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_input_jerk_of_a_step_input():
    # z jumps from 0 to 1 on axis 0 at step 2, rate 10 Hz (dt = 0.1 s).
    z = np.zeros((6, 2))
    z[2:, 0] = 1.0
    # z = [0,0,1,1,1,1]: d1 = [0,1,0,0,0], d2 = [1,-1,0,0], d3 = [-2,1,0]; |d3| / dt^3 = [2000, 1000, 0]
    assert input_jerk(z, 10.0) == pytest.approx(1000.0)


def test_input_jerk_is_zero_for_constant_velocity_and_acceleration():
    t = np.arange(20)[:, None] * 0.1
    assert input_jerk(np.hstack([t, -t]), 10.0) == pytest.approx(0.0, abs=1e-9)
    assert input_jerk(np.hstack([t**2, t**2]), 10.0) == pytest.approx(0.0, abs=1e-7)
    # a cubic z = t^3 has third derivative 6 on each axis
    assert input_jerk(np.hstack([t**3, np.zeros_like(t)]), 10.0) == pytest.approx(6.0)
    assert input_jerk(np.zeros((3, 2)), 10.0) == 0.0


def test_path_length_and_edges_and_means():
    assert path_length(np.array([[0, 0, 0], [3, 4, 0], [3, 4, 1.0]])) == pytest.approx(6.0)
    assert path_length(np.zeros((1, 3))) == 0.0
    assert count_rising_edges([True, True, False, True, False, False, True]) == 3
    assert count_rising_edges([]) == 0
    assert mean_or_none([]) is None and mean_or_none([1, 2]) == 1.5
    assert failures_by_cause([None, "timeout", "dropped", "timeout"]) == {"dropped": 1, "timeout": 2}
    assert not math.isnan(input_jerk(np.random.default_rng(0).uniform(-1, 1, (30, 2)), 10.0))
