"""`report.md`: the results of an evaluation as Markdown tables, one section per condition."""

from __future__ import annotations

from collections.abc import Sequence

METRIC_COLUMNS: tuple[tuple[str, str], ...] = (
    ("success", "success (95% CI)"),
    ("time_s", "time to completion (s)"),
    ("corrections", "corrections / ep."),
    ("mode_switches", "mode switches / ep."),
    ("input_jerk", "input jerk (1/s^3)"),
    ("path_length_m", "path length (m)"),
    ("failures", "failures by cause"),
)


def _number(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _cell(summary: dict, key: str) -> str:
    if key == "success":
        lower, upper = summary["success_ci"]
        rate = summary["success_rate"]
        rate_text = "n/a" if rate is None else f"{100 * rate:.0f}%"
        return f"{rate_text} [{100 * lower:.0f}, {100 * upper:.0f}] ({summary['successes']}/{summary['n_episodes']})"
    if key == "failures":
        return ", ".join(f"{cause} {count}" for cause, count in summary["failures"].items()) or "none"
    if key == "input_jerk":
        return _number(summary[key], 0)
    return _number(summary[key], 2 if key != "path_length_m" else 3)


def _table(rows: Sequence[tuple[str, dict]], first_column: str) -> list[str]:
    header = [first_column] + [title for _, title in METRIC_COLUMNS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, summary in rows:
        lines.append("| " + " | ".join([name] + [_cell(summary, key) for key, _ in METRIC_COLUMNS]) + " |")
    return lines


def render_report(results: dict, figure_names: Sequence[str] = ()) -> str:
    """Markdown for `results` (the `aggregate.build_results` object) linking the given figures."""
    settings = results["settings"]
    lines = ["# Evaluation report", ""]
    lines += [f"- {key}: {value}" for key, value in sorted(settings.items())]
    lines += [
        "",
        "Success: Wilson 95% interval in brackets. Time: mean over successful episodes (simulated s). "
        "Input jerk: mean norm of the third derivative of the joystick position (see "
        "`lilac_robot/evaluation/metrics.py`).",
        "",
    ]
    for condition, body in results["conditions"].items():
        methods = body["methods"]
        lines += [f"## Condition: {condition}", "", "### All tasks", ""]
        lines += _table(list(methods.items()), "method")
        lines.append("")
        tasks = list(dict.fromkeys(task for summary in methods.values() for task in summary["tasks"]))
        for task in tasks:
            rows = [(method, summary["tasks"][task]) for method, summary in methods.items() if task in summary["tasks"]]
            lines += [f"### {task}", ""] + _table(rows, "method") + [""]
    if figure_names:
        lines += ["## Figures", ""] + [f"![{name}]({name})" for name in figure_names] + [""]
    return "\n".join(lines)
