# Exercised by tests/test_dataset_cli.py
"""What a dataset holds, at a glance: counts per intent, steps, utterances and action statistics."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from lilac_robot.data.episode import ACTION_DIMS, Episode
from lilac_robot.intents import INTENT_IDS


def _action_statistics(episodes: Sequence[Episode], space: str) -> dict[str, list[float]]:
    """Per-dimension mean, standard deviation and largest magnitude of one action space's rows."""
    rows = np.concatenate([e.actions(space) for e in episodes]) if episodes else np.zeros((0, ACTION_DIMS[space]))  # type: ignore[arg-type]
    if rows.shape[0] == 0:
        return {"mean": [], "std": [], "abs_max": []}
    return {
        "mean": np.round(rows.mean(axis=0), 6).tolist(),
        "std": np.round(rows.std(axis=0), 6).tolist(),
        "abs_max": np.round(np.abs(rows).max(axis=0), 6).tolist(),
    }


def summarize(episodes: Sequence[Episode]) -> dict[str, Any]:
    """A JSON-ready summary: `episodes` (total), `by_intent` {intent: episodes}, `by_source`,
    `by_split` (metadata "split", where present), `steps` (total/min/mean/max), `duration_s`,
    `utterances` {intent: {"total", "distinct"}}, and `actions` {space: per-dimension statistics}
    (ee-delta: m and rad per control step; joint-delta: rad per control step)."""
    steps = np.array([e.num_steps for e in episodes], dtype=int)
    order = {intent: i for i, intent in enumerate(INTENT_IDS)}
    by_intent = Counter(e.intent for e in episodes)
    utterances: dict[str, dict[str, int]] = {}
    for intent in sorted({u.intent for e in episodes for u in e.utterances}, key=lambda i: order.get(i, len(order))):
        texts = [u.text for e in episodes for u in e.utterances if u.intent == intent]
        utterances[intent] = {"total": len(texts), "distinct": len(set(texts))}
    return {
        "episodes": len(episodes),
        "by_intent": {intent: by_intent[intent] for intent in sorted(by_intent, key=lambda i: order.get(i, len(order)))},
        "by_source": dict(Counter(e.source for e in episodes)),
        "by_split": dict(Counter(str(e.metadata["split"]) for e in episodes if "split" in e.metadata)),
        "steps": {
            "total": int(steps.sum()),
            "min": int(steps.min()) if steps.size else 0,
            "mean": round(float(steps.mean()), 2) if steps.size else 0.0,
            "max": int(steps.max()) if steps.size else 0,
        },
        "duration_s": round(float(sum(e.num_steps / e.control_rate_hz for e in episodes)), 2),
        "control_rates_hz": sorted({float(e.control_rate_hz) for e in episodes}),
        "object_names": list(episodes[0].object_names) if episodes else [],
        "utterances": utterances,
        "actions": {space: _action_statistics(episodes, space) for space in ACTION_DIMS},
    }


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as readable text (what `lilac data info` prints without --json); `complete`
    (added by the command for a dataset folder) False adds a line saying so."""
    lines = [
        f"episodes: {summary['episodes']}  (steps {summary['steps']['total']}: min {summary['steps']['min']}, "
        f"mean {summary['steps']['mean']}, max {summary['steps']['max']}; {summary['duration_s']} s at "
        f"{', '.join(f'{r:g}' for r in summary['control_rates_hz'])} Hz)",
        "sources: " + ", ".join(f"{k} {v}" for k, v in summary["by_source"].items()),
    ]
    if not summary.get("complete", True):
        lines.append("INCOMPLETE: generation was interrupted; finish it with lilac data generate --resume --out FOLDER")
    if summary["by_split"]:
        lines.append("splits: " + ", ".join(f"{k} {v}" for k, v in summary["by_split"].items()))
    lines.append(f"objects: {', '.join(summary['object_names'])}")
    lines.append(f"{'intent':<20}{'episodes':>9}{'utterances':>12}{'distinct':>10}")
    for intent, count in summary["by_intent"].items():
        said = summary["utterances"].get(intent, {"total": 0, "distinct": 0})
        lines.append(f"{intent:<20}{count:>9}{said['total']:>12}{said['distinct']:>10}")
    for space, stats in summary["actions"].items():
        unit = "m | rad per step" if space == "ee-delta" else "rad per step"
        lines.append(f"actions {space} ({unit}):")
        for name in ("mean", "std", "abs_max"):
            lines.append(f"  {name:<8}" + " ".join(f"{v:+.4f}" for v in stats[name]))
    return "\n".join(lines)
