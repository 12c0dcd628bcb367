# Exercised by tests/test_lerobot.py
"""Camera frames of a recorded simulated episode, drawn from its recorded states (for `--video` exports).

A kinematic render, not a re-simulation: for every step the scene of the episode's seed is posed
as the episode recorded it and drawn, with no physics step in between.

- The arm's joints and the two fingers (half the gripper width each) as recorded.
- Every tracked object at its recorded position. Orientations are not recorded: an object starts
  as the seed placed it; while it moves rigidly with the tool (its offset from the TCP, in the
  tool frame, changes by less than `CARRIED_TOLERANCE_M` over a step) it turns with the tool; it
  keeps its last orientation otherwise.
- The marbles (not recorded) ride in the cup at their settled offsets, so a pour shows the tilt but
  not the marbles leaving the cup.

So the arm and the objects' positions are exact; only object orientations outside a carry, and the
marbles, are approximations.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.world.render import Renderer
from lilac_robot.world import rotations
from lilac_robot.world.marbles import settled_cup_contents
from lilac_robot.world.scene import World

CARRIED_TOLERANCE_M = 0.002
VIDEO_WIDTH = 320
VIDEO_HEIGHT = 240


def object_orientations(episode: Episode, initial_quats: np.ndarray) -> np.ndarray:
    """(T, N, 4) object orientations (w, x, y, z) by the carry rule of the module docstring."""
    tool = rotations.batch(episode.ee_quat)
    # Offsets of the objects from the TCP in the tool frame: R_t^T (o_t - p_t), (T, N, 3).
    offsets = np.einsum("tji,tnj->tni", tool.as_matrix(), episode.object_positions - episode.ee_position[:, None, :])
    quats = np.empty(episode.object_positions.shape[:2] + (4,))
    quats[0] = initial_quats
    for t in range(1, episode.num_steps):
        carried = np.linalg.norm(offsets[t] - offsets[t - 1], axis=1) < CARRIED_TOLERANCE_M
        turn = tool[t] * tool[t - 1].inv()
        quats[t] = quats[t - 1]
        if carried.any():
            quats[t, carried] = rotations.wxyz(turn * rotations.batch(quats[t - 1, carried]))
    return quats


class EpisodeFilm:
    """Draws recorded episodes from one camera; one MuJoCo world and renderer for all of them."""

    def __init__(self, camera: str, width: int = VIDEO_WIDTH, height: int = VIDEO_HEIGHT) -> None:
        self.world = World(0)
        self.renderer = Renderer(self.world, width=width, height=height, camera=camera)
        self._cup_contents = settled_cup_contents()

    def frames(self, episode: Episode, where: str) -> Iterator[np.ndarray]:
        """(height, width, 3) uint8 images, one per step of `episode`."""
        if episode.seed is None:
            raise UserInputError(f"{where} has no scene seed (it was not simulated), so it cannot be rendered; export without --video")
        world = self.world
        world.reset(int(episode.seed), str(episode.metadata.get("condition", "nominal")))
        names = list(episode.object_names)
        initial = np.array([world.object_pose(name)[1] for name in names])
        quats = object_orientations(episode, initial)
        cup = names.index("cup") if "cup" in names else None
        cup_rest = rotations.batch(self._cup_contents.cup_quat)
        for t in range(episode.num_steps):
            marbles = None
            if cup is not None:
                turn = rotations.batch(quats[t, cup]) * cup_rest.inv()
                marbles = episode.object_positions[t, cup] + turn.apply(self._cup_contents.marble_offsets)
            poses = {name: (episode.object_positions[t, index], quats[t, index]) for index, name in enumerate(names)}
            world.set_pose(episode.joint_positions[t], float(episode.gripper_width[t]), poses, marbles)
            yield self.renderer.render()

    def close(self) -> None:
        self.renderer.close()
