"""Offscreen rendering of a `World` to RGB arrays, PNG files and MP4 videos.

MuJoCo renders through EGL (Mesa works without a display), or OSMesa where no EGL library is
installed; `lilac_robot.world` chooses the backend (`MUJOCO_GL`) before mujoco is first imported.
Files are written atomically (`io.atomic_path`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np

from lilac_robot.io import atomic_path
from lilac_robot.world.scene import World
from lilac_robot.world.scene_build import CAMERAS

DEFAULT_CAMERA: Final[str] = "user"
VIDEO_FPS: Final[int] = 10


class Renderer:
    """Renders one world from a named camera (`scene_build.CAMERAS`: user, front, top)."""

    def __init__(self, world: World, width: int = 640, height: int = 480, camera: str = DEFAULT_CAMERA):
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; choose one of: {', '.join(CAMERAS)}")
        import mujoco

        self.world = world
        self.camera = camera
        self._renderer = mujoco.Renderer(world.model, height=height, width=width)

    def render(self) -> np.ndarray:
        """(height, width, 3) uint8 image of the current state."""
        self._renderer.update_scene(self.world.data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()


def write_png(image: np.ndarray, path: Path) -> None:
    """Write an RGB image to `path` atomically."""
    import imageio.v3 as iio

    with atomic_path(Path(path)) as tmp:
        iio.imwrite(tmp, image, extension=".png")


def write_mp4(frames: list[np.ndarray], path: Path, fps: int = VIDEO_FPS) -> None:
    """Encode RGB frames (all the same size) as an H.264 MP4 at `path` (imageio-ffmpeg), atomically."""
    import imageio_ffmpeg

    if not frames:
        raise ValueError("write_mp4 needs at least one frame")
    height, width = frames[0].shape[:2]
    with atomic_path(Path(path)) as tmp:
        # The temporary name ends in .tmp, so the container format is named explicitly.
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (width, height), fps=fps, codec="libx264", macro_block_size=8, output_params=["-f", "mp4"]
        )
        writer.send(None)
        try:
            for frame in frames:
                writer.send(np.ascontiguousarray(frame))
        finally:
            writer.close()
