"""Offscreen rendering of the real scene to PNG and MP4."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np

from lilac_robot.world.render import Renderer, write_mp4, write_png
from lilac_robot.world.scene import World


def test_png_and_mp4_round_trip(tmp_path: Path) -> None:
    world = World(0)
    renderer = Renderer(world, width=160, height=120, camera="front")
    first = renderer.render()
    world.set_gripper(1.0)
    world.step(100)
    frames = [first, renderer.render(), renderer.render()]
    renderer.close()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8 and first.std() > 10  # not blank
    write_png(first, tmp_path / "scene.png")
    np.testing.assert_array_equal(iio.imread(tmp_path / "scene.png"), first)
    write_mp4(frames, tmp_path / "clip.mp4", fps=10)
    video = iio.imread(tmp_path / "clip.mp4")
    assert video.shape == (3, 120, 160, 3)
    assert list(p.name for p in tmp_path.iterdir()) in (["scene.png", "clip.mp4"], ["clip.mp4", "scene.png"])
