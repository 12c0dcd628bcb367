# Exercised by tests/test_lerobot.py
"""Statistics of a LeRobot export (`meta/stats.json`, and per episode in `meta/episodes`): for every
numeric feature, per dimension, min, max, mean, std (population), count and the q01 ... q99
quantiles (numpy's linear interpolation) over all frames; for videos, per colour channel of pixel
values scaled to [0, 1], shaped (3, 1, 1) as LeRobot stores image statistics."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from lilac_robot.data import lerobot_format as fmt


def statistics(values: np.ndarray) -> dict[str, list]:
    """The statistics of the module docstring over rows of `values` (n, d)."""
    rows = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    stats: dict[str, list] = {
        "min": rows.min(axis=0).tolist(),
        "max": rows.max(axis=0).tolist(),
        "mean": rows.mean(axis=0).tolist(),
        "std": rows.std(axis=0).tolist(),
        "count": [int(len(rows))],
    }
    for q in fmt.QUANTILES:
        stats[f"q{int(round(q * 100)):02d}"] = np.quantile(rows, q, axis=0).tolist()
    return stats


BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def bookkeeping_statistics(columns: dict[str, np.ndarray]) -> dict[str, dict[str, list]]:
    """Statistics of LeRobot's per-frame bookkeeping columns and of the (all false) intervention flag."""
    frames = len(next(iter(columns.values())))
    return {fmt.INTERVENTION_KEY: statistics(np.zeros((frames, 1)))} | {
        name: statistics(values[:, None]) for name, values in columns.items()
    }


def image_statistics(frames: np.ndarray) -> dict[str, list]:
    """Per-channel statistics of uint8 frames (n, h, w, 3), pixel values scaled to [0, 1], shaped (3, 1, 1)."""
    pixels = frames.reshape(-1, 3).astype(np.float64) / 255.0
    flat = statistics(pixels)
    return {key: ([[[v]] for v in value] if key != "count" else [int(len(frames))]) for key, value in flat.items()}


def row_stats(row: dict[str, Any], feature: str) -> dict[str, list]:
    """One feature's statistics from an episode row's flattened stats/<feature>/<stat> columns."""
    prefix = f"stats/{feature}/"
    return {key.removeprefix(prefix): value for key, value in row.items() if key.startswith(prefix)}


def merge_image_statistics(parts: Sequence[dict[str, list]]) -> dict[str, list]:
    """Dataset image statistics from per-episode ones: count-weighted mean and pooled std, min of mins, max of maxes;
    quantiles as count-weighted means of the episodes' quantiles (an approximation, as LeRobot's own aggregation)."""
    counts = np.array([p["count"][0] for p in parts], dtype=np.float64)
    weights = counts / counts.sum()
    means = np.array([p["mean"] for p in parts])
    variances = np.array([p["std"] for p in parts]) ** 2
    mean = np.tensordot(weights, means, axes=1)
    variance = np.tensordot(weights, variances + (means - mean) ** 2, axes=1)
    merged = {
        "min": np.min([p["min"] for p in parts], axis=0).tolist(),
        "max": np.max([p["max"] for p in parts], axis=0).tolist(),
        "mean": mean.tolist(),
        "std": np.sqrt(variance).tolist(),
        "count": [int(counts.sum())],
    }
    for key in parts[0]:
        if key.startswith("q"):
            merged[key] = np.tensordot(weights, np.array([p[key] for p in parts]), axes=1).tolist()
    return merged
