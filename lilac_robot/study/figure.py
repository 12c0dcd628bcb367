# Exercised by tests/test_study_simulated.py
"""The study's Fig. 4 (as the paper lays it out), drawn with matplotlib's Agg backend.

Left column, one panel each: success rate, time (s) and input jerk per condition; a bar is the
mean over participants, a grey line joins each participant's values across conditions (so paired
differences show), a dot is one participant. Right column: the questionnaire per item, the 7-point
items (1..7, higher is better) above and the NASA-TLX subscales with raw-tlx (0..100, lower is
less workload) below; bars are condition means, dots participants. Simulated participants are
named in the title.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from lilac_robot.evaluation.figures import METHOD_COLOURS  # noqa: E402
from lilac_robot.io import atomic_path  # noqa: E402
from lilac_robot.study.questionnaire import RAW_TLX, Item  # noqa: E402

LEFT_PANELS: Final[tuple[tuple[str, str, float | None], ...]] = (
    ("success", "success rate", 1.05),
    ("time_s", "time (s)", None),
    ("input_jerk", "input jerk (1/s³)", None),
)  # (measure, axis label, top of the axis or None for matplotlib's)


def _paired_panel(
    axis: Any, conditions: Sequence[str], by_participant: dict[str, dict[str, float]], ylabel: str, top: float | None
) -> None:
    x = np.arange(len(conditions))
    means = [
        np.mean([v[c] for v in by_participant.values() if c in v]) if any(c in v for v in by_participant.values()) else 0.0
        for c in conditions
    ]
    axis.bar(x, means, color=[METHOD_COLOURS.get(c, "tab:gray") for c in conditions], alpha=0.55, width=0.6)
    for values in by_participant.values():
        shown = [i for i, c in enumerate(conditions) if c in values]
        axis.plot(shown, [values[conditions[i]] for i in shown], color="0.4", linewidth=0.8, marker="o", markersize=3.5)
    axis.set_xticks(x, conditions)
    axis.set_ylabel(ylabel)
    axis.set_ylim(0.0, top)


def _item_panel(
    axis: Any,
    conditions: Sequence[str],
    keys: Sequence[str],
    labels: Sequence[str],
    values: dict[str, dict[str, dict[str, float]]],
    ylim: tuple[float, float],
    ylabel: str,
) -> None:
    width = 0.8 / max(1, len(conditions))
    rng = np.random.default_rng(0)  # fixed jitter: the figure is the same every time
    for j, condition in enumerate(conditions):
        colour = METHOD_COLOURS.get(condition, "tab:gray")
        for i, key in enumerate(keys):
            samples = [v[condition] for v in values.get(key, {}).values() if condition in v]
            centre = i - 0.4 + width * (j + 0.5)
            if samples:
                axis.bar(centre, np.mean(samples), width=width * 0.9, color=colour, alpha=0.55, label=condition if i == 0 else None)
                axis.scatter(centre + rng.uniform(-0.2, 0.2, len(samples)) * width, samples, s=9, color="0.25", zorder=3)
    axis.set_xticks(np.arange(len(keys)), labels, rotation=30, ha="right")
    axis.set_ylim(*ylim)
    axis.set_ylabel(ylabel)
    axis.legend(fontsize=7, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=len(conditions), frameon=False)


def plot_study(
    path: Path,
    conditions: Sequence[str],
    items: Sequence[Item],
    values: dict[str, dict[str, dict[str, float]]],
    title: str,
    simulated: bool,
) -> Path:
    """Write the figure of the module docstring to `path` (PNG, atomically); returns `path`."""
    likert = [item for item in items if item.scale == "likert7"]
    tlx = [item for item in items if item.scale == "tlx"]
    figure = plt.figure(figsize=(12, 8), constrained_layout=True)
    grid = figure.add_gridspec(6, 2, width_ratios=(1.0, 1.6))
    for row, (measure, label, top) in enumerate(LEFT_PANELS):
        _paired_panel(figure.add_subplot(grid[2 * row : 2 * row + 2, 0]), conditions, values.get(measure, {}), label, top)
    right = [(likert, (0.5, 7.5), "rating (1-7, higher is better)"), (tlx, (0, 105), "NASA-TLX (0-100, lower is less load)")]
    right = [panel for panel in right if panel[0]]
    rows_each = 6 // max(1, len(right))
    for n, (panel_items, ylim, ylabel) in enumerate(right):
        keys = [item.key for item in panel_items] + ([RAW_TLX] if panel_items is tlx and RAW_TLX in values else [])
        labels = [item.label for item in panel_items] + (["raw TLX"] if len(keys) > len(panel_items) else [])
        _item_panel(figure.add_subplot(grid[n * rows_each : (n + 1) * rows_each, 1]), conditions, keys, labels, values, ylim, ylabel)
    n = len({p for by in values.values() for p in by})
    figure.suptitle(f"{title}: {n} {'SIMULATED participants' if simulated else 'participants'}")
    with atomic_path(Path(path)) as staging:
        figure.savefig(staging, dpi=110, format="png")
    plt.close(figure)
    return Path(path)
