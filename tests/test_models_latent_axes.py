"""Demonstrated latent axes (lilac_robot.models.latent_axes): which latent directions an utterance's
demonstrations use, and the basis restricted to them. Pure numpy maths, no model needed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lilac_robot.models.latent_axes import UNUSED_FRACTION, demonstrated_axis, load_latent_axes, restrict, save_latent_axes


def test_one_dimensional_latents_give_their_direction_with_a_fixed_sign() -> None:
    rng = np.random.default_rng(0)
    direction = np.array([0.6, -0.8])
    latents = np.outer(rng.uniform(-1, 1, 200), direction) + rng.normal(0, 0.01, (200, 2))
    axis = demonstrated_axis(latents)
    assert axis is not None and abs(float(axis @ direction)) > 0.999
    assert axis[np.argmax(np.abs(axis))] > 0
    assert np.allclose(demonstrated_axis(-latents), axis)


def test_latents_spread_over_both_directions_keep_both() -> None:
    rng = np.random.default_rng(1)
    assert demonstrated_axis(rng.uniform(-1, 1, (200, 2))) is None
    # just above the threshold: the weaker direction carries 2 x UNUSED_FRACTION of the energy
    weak = np.sqrt(2 * UNUSED_FRACTION / (1 - 2 * UNUSED_FRACTION))
    signs = rng.choice([-1.0, 1.0], (400, 2))
    assert demonstrated_axis(signs * np.array([1.0, weak])) is None
    assert demonstrated_axis(signs * np.array([1.0, 0.5 * np.sqrt(UNUSED_FRACTION)])) is not None
    assert demonstrated_axis(np.zeros((0, 2))) is None and demonstrated_axis(np.zeros((5, 2))) is None


def test_restrict_keeps_the_demonstrated_combination_and_zero_motion_at_zero() -> None:
    basis = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]])
    axis = np.array([0.8, 0.6])
    restricted = restrict(basis, axis)
    np.testing.assert_allclose(restricted, [[0.8, 0, 0, 0, 0.6, 0], [0, 0, 0, 0, 0, 0]])
    assert np.array_equal(restricted.T @ np.zeros(2), np.zeros(6))
    assert restrict(basis, None) is basis


def test_axes_round_trip_through_the_run_file(tmp_path: Path) -> None:
    axes = {"go left": np.array([1.0, 0.0]), "pick up the banana": None}
    save_latent_axes(tmp_path, axes)
    loaded = load_latent_axes(tmp_path)
    assert loaded["pick up the banana"] is None and np.allclose(loaded["go left"], [1.0, 0.0])
    assert load_latent_axes(tmp_path / "missing") == {}
