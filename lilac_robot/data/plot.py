# Exercised by tests/test_dataset_cli.py
"""3-D picture of a dataset: the tool-centre-point path of every episode, one colour per intent."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; never opens a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from lilac_robot.data.episode import Episode  # noqa: E402
from lilac_robot.intents import INTENT_IDS  # noqa: E402
from lilac_robot.io import atomic_path  # noqa: E402
from lilac_robot.world.arm import gripper_closed  # noqa: E402


def gripper_closing_steps(episode: Episode) -> np.ndarray:
    """Steps at which the gripper command switches from open to closed (an episode that starts
    closed, like a correction while holding, has no closing at step 0)."""
    closed = gripper_closed(episode.gripper_command)
    return np.flatnonzero(closed[1:] & ~closed[:-1]) + 1


def plot_tcp_paths(episodes: Sequence[Episode], out_path: Path, *, title: str = "") -> None:
    """Draw each episode's TCP path (base frame, m) in 3-D, coloured by intent, with a black dot
    where the gripper closes and a white-filled dot at each path's start; write a PNG atomically."""
    figure = plt.figure(figsize=(9, 7), dpi=120)
    axes = figure.add_subplot(projection="3d")
    intents = sorted({e.intent for e in episodes}, key=lambda i: INTENT_IDS.index(i) if i in INTENT_IDS else len(INTENT_IDS))
    palette = plt.get_cmap("tab10" if len(intents) <= 10 else "tab20")
    colour_of = {intent: palette(i) for i, intent in enumerate(intents)}
    for episode in episodes:
        path = episode.ee_position
        axes.plot(path[:, 0], path[:, 1], path[:, 2], color=colour_of[episode.intent], linewidth=0.8, alpha=0.8)
        axes.scatter(*path[0], color="white", edgecolors=colour_of[episode.intent], s=10)
        closings = gripper_closing_steps(episode)
        if closings.size:
            axes.scatter(path[closings, 0], path[closings, 1], path[closings, 2], color="black", s=14, marker="o")
    axes.set_xlabel("x forward (m)")
    axes.set_ylabel("y left (m)")
    axes.set_zlabel("z up (m)")
    axes.set_title(title or f"TCP paths of {len(episodes)} episodes (base frame)")
    handles = [Line2D([], [], color=colour_of[intent], label=intent) for intent in intents]  # in intent order
    handles.append(Line2D([], [], color="black", marker="o", linestyle="", markersize=4, label="gripper closes"))
    axes.legend(handles=handles, loc="upper left", fontsize=7, ncol=2)
    figure.tight_layout()
    with atomic_path(Path(out_path)) as tmp:
        figure.savefig(tmp, format="png")
    plt.close(figure)
