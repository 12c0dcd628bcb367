# Exercised by tests/test_sweep.py
"""The outputs of `lilac sweep`: one table (sweep.json, sweep.md) and one plot per swept axis.

sweep.json: `{"spec": {...}, "swept_axes": [...], "rows": [...]}`, one row per grid point with its
axis values (`demos_per_task`, `aggregation_rounds`, `seeds`, `methods`, `conditions`, `users`),
the `cell` that ran it and that cell's `success_rate`, `success_ci` (95 % Wilson), `time_s`,
`corrections` and `input_jerk` (definitions in `evaluation.metrics`), pooled over the SPEC's tasks,
and `pipeline_s`: the wall seconds this sweep spent generating, aggregating and training what the
cell's run needs (`SweepRunner.pipeline_seconds`; shared stages count in every cell using them).

sweep_<axis>.png: success rate (mean over the other axes' values) against the axis' values, one
line per method (a single line when the axis is the method itself).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from lilac_robot.sweeps.spec import AXES, SweepSpec
from lilac_robot.io import atomic_path, write_json_atomic, write_text_atomic


def _number(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _markdown(spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> str:
    header = [*AXES, "success", "95% CI", "time s", "corrections", "input jerk", "pipeline s"]
    lines = [
        f"# Sweep: {len(rows)} grid points over {', '.join(spec.tasks)}, {spec.episodes} episodes per task and cell",
        "",
        "| " + " | ".join(header) + " |",
        "|" + " --- |" * len(header),
    ]
    for row in rows:
        low, high = row["success_ci"]
        values = [str(row[axis]) for axis in AXES] + [
            f"{row['success_rate']:.2f}",
            f"{low:.2f}-{high:.2f}",
            _number(row["time_s"], 1),
            _number(row["corrections"], 2),
            _number(row["input_jerk"], 1),
            _number(row.get("pipeline_s"), 0),
        ]
        lines.append("| " + " | ".join(values) + " |")
    plots = [f"![success against {axis}](sweep_{axis}.png)" for axis in spec.swept_axes()]
    return "\n".join(lines + ([""] + plots if plots else [])) + "\n"


def plot_axis(rows: Sequence[dict[str, Any]], axis: str, path: Path) -> None:
    """Success rate against `axis` (module docstring), written atomically to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = list(dict.fromkeys(row[axis] for row in rows))
    series = ["all"] if axis == "methods" else list(dict.fromkeys(row["methods"] for row in rows))
    figure, ax = plt.subplots(figsize=(5.5, 3.6))
    for name in series:
        means = []
        for value in values:
            chosen = [r["success_rate"] for r in rows if r[axis] == value and (name == "all" or r["methods"] == name)]
            means.append(sum(chosen) / len(chosen) if chosen else float("nan"))
        ax.plot(range(len(values)), means, marker="o", label=name)
    ax.set_xticks(range(len(values)), [str(v) for v in values])
    ax.set_xlabel(axis.replace("_", " "))
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    if axis != "methods":
        ax.legend(title="method")
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=110)
    plt.close(figure)


def write_report(out: Path, spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Write sweep.json, sweep.md and the plots into `out`; return sweep.json's object."""
    document = {"spec": asdict(spec), "swept_axes": spec.swept_axes(), "rows": list(rows)}
    for axis in spec.swept_axes():
        plot_axis(rows, axis, out / f"sweep_{axis}.png")
    write_text_atomic(out / "sweep.md", _markdown(spec, rows))
    write_json_atomic(out / "sweep.json", document)
    return document
