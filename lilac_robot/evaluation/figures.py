# Exercised by tests/test_evaluation_report.py
"""Matplotlib figures of an evaluation (Agg backend: files only, no display needed).

- `plot_trajectories`: one 3-D panel per task with one end-effector path per method, solid while
  the instruction's control space is in force and dashed while a language correction is (the
  paper's Figs. 3, 6, 7). The path drawn for a method is its episode with the lowest seed.
- `plot_method_bars`: success rate with its 95 % Wilson interval and mean input jerk with its
  standard error, per method (the paper's Fig. 4).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from lilac_robot.evaluation.records import EpisodeRecord  # noqa: E402
from lilac_robot.io import atomic_path  # noqa: E402

METHOD_COLOURS: dict[str, str] = {
    "lilac": "tab:orange",
    "lila": "tab:blue",
    "endeff": "tab:purple",
    "nolang": "tab:gray",
    "imitation": "tab:green",
}


def constant_runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """Split a boolean sequence into maximal runs: (start, stop exclusive, value)."""
    runs: list[tuple[int, int, bool]] = []
    start = 0
    for index in range(1, len(flags) + 1):
        if index == len(flags) or flags[index] != flags[start]:
            runs.append((start, index, bool(flags[start])))
            start = index
    return runs


def _save(figure: plt.Figure, out_path: Path) -> None:
    with atomic_path(out_path) as tmp:
        figure.savefig(tmp, format=out_path.suffix.lstrip(".") or "png", dpi=110, bbox_inches="tight")
    plt.close(figure)


def draw_path(axes, record: EpisodeRecord, colour: str, label: str) -> None:
    """Draw one episode's TCP path on 3-D `axes`: dashed while a correction is active."""
    path = record.ee_path_base
    if len(path) == 0:
        return
    flags = record.correction_active if len(record.correction_active) == len(path) else np.zeros(len(path), bool)
    for start, stop, correcting in constant_runs(flags):
        segment = path[start : min(stop + 1, len(path))]  # overlap one point so the line is continuous
        axes.plot(*segment.T, color=colour, linestyle="--" if correcting else "-", linewidth=1.6, label=label if start == 0 else None)
    axes.scatter(*path[0], color=colour, marker="o", s=18)
    axes.scatter(*path[-1], color=colour, marker="*" if record.success else "x", s=45)


def representative_episodes(records: Sequence[EpisodeRecord]) -> dict[tuple[str, str], EpisodeRecord]:
    """(task, method) -> the episode with the lowest seed (deterministic choice for the figures)."""
    chosen: dict[tuple[str, str], EpisodeRecord] = {}
    for record in records:
        key = (record.task, record.method)
        if key not in chosen or record.seed < chosen[key].seed:
            chosen[key] = record
    return chosen


def plot_trajectories(records: Sequence[EpisodeRecord], out_path: Path, title: str = "") -> None:
    """One 3-D panel per task; see the module docstring. Writes `out_path` atomically."""
    chosen = representative_episodes(records)
    tasks = list(dict.fromkeys(task for task, _ in chosen))
    columns = min(3, max(1, len(tasks)))
    rows = int(np.ceil(len(tasks) / columns)) or 1
    figure = plt.figure(figsize=(5.0 * columns, 4.4 * rows))
    for index, task in enumerate(tasks):
        axes = figure.add_subplot(rows, columns, index + 1, projection="3d")
        for (task_of, method), record in chosen.items():
            if task_of == task:
                outcome = "success" if record.success else (record.failure_cause or "failure")
                draw_path(axes, record, METHOD_COLOURS.get(method, "black"), f"{method} ({outcome})")
        axes.set_title(task)
        axes.set_xlabel("x (m)")
        axes.set_ylabel("y (m)")
        axes.set_zlabel("z (m)")
        axes.legend(fontsize=7, loc="upper left")
    figure.suptitle(title or "End-effector paths (dashed: language correction in force)")
    _save(figure, Path(out_path))


def plot_method_bars(methods: dict[str, dict], out_path: Path, title: str = "") -> None:
    """Success (with Wilson 95 % interval) and input jerk (with s.e.m.) per method; see docstring."""
    names = list(methods)
    positions = np.arange(len(names))
    colours = [METHOD_COLOURS.get(name, "black") for name in names]
    rates = np.array([methods[n]["success_rate"] or 0.0 for n in names])
    lower = np.array([methods[n]["success_ci"][0] for n in names])
    upper = np.array([methods[n]["success_ci"][1] for n in names])
    jerks = np.array([methods[n]["input_jerk"] or 0.0 for n in names])
    jerk_sem = np.array([methods[n]["input_jerk_sem"] or 0.0 for n in names])

    figure, (success_axes, jerk_axes) = plt.subplots(1, 2, figsize=(4 + 1.3 * len(names), 3.8))
    success_axes.bar(
        positions, 100 * rates, color=colours, yerr=100 * np.clip(np.vstack([rates - lower, upper - rates]), 0.0, None), capsize=4
    )
    success_axes.set_ylim(0, 105)
    success_axes.set_ylabel("success rate (%)")
    success_axes.set_title("Success (95% Wilson CI)")
    jerk_axes.bar(positions, jerks, color=colours, yerr=jerk_sem, capsize=4)
    jerk_axes.set_ylabel("input jerk (deflection / s^3)")
    jerk_axes.set_title("Input jerk (mean ± s.e.m.)")
    for axes in (success_axes, jerk_axes):
        axes.set_xticks(positions, names)
    figure.suptitle(title)
    figure.tight_layout()
    _save(figure, Path(out_path))
