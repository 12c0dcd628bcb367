# Exercised by tests/test_study_simulated.py
"""`lilac study report`: a study's results as a folder (written whole through `folders.atomic_directory`).

    DIR/
      report.md        the design, per-condition means (SD), the paired tests, the figure
      fig4.png         `study.figure.plot_study`
      stats.json       `study.results.summarise`: per condition success, time, jerk and
                       questionnaire means; per measure the Friedman test and the Holm-corrected
                       Wilcoxon pairs; the per-participant values they came from
      trials.csv       every scored trial (`results.TRIAL_COLUMNS`)
      answers.csv      every questionnaire answer and derived score (`results.ANSWER_COLUMNS`)

A simulated study says so in the report's title, the figure's title, stats.json ("simulated") and
every CSV row.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Final

from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.io import write_json_atomic, write_text_atomic
from lilac_robot.study.figure import plot_study
from lilac_robot.study.record import StudyFolder
from lilac_robot.study.results import ANSWER_COLUMNS, TRIAL_COLUMNS, TRIAL_MEASURES, answer_rows, rated_items, summarise, trial_rows

REPORT_KIND: Final[str] = "study-report"
FIGURE_FILE: Final[str] = "fig4.png"
MEASURE_LABELS: Final[dict[str, str]] = {"success": "success rate", "time_s": "time (s)", "input_jerk": "input jerk (1/s^3)"}


def _csv(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _mean_sd(cell: dict[str, Any]) -> str:
    if cell["mean"] is None:
        return "n/a"
    return f"{cell['mean']:.2f}" + (f" ({cell['sd']:.2f})" if cell["sd"] is not None else "") + f", n={cell['n']}"


def _tests_table(summary: dict[str, Any], measures: list[str], labels: dict[str, str]) -> list[str]:
    lines = ["| measure | n | Friedman chi2 | p | Kendall's W | pair | W | p | p (Holm) | rank-biserial r |", "|" + "---|" * 10]
    for measure in measures:
        test = summary["tests"][measure]
        friedman = test["friedman"]
        first = [labels.get(measure, measure), str(test["n"])]
        first += (
            ["-", "-", "-"] if friedman is None else [f"{friedman['chi2']:.2f}", f"{friedman['p']:.3f}", f"{friedman['kendall_w']:.2f}"]
        )
        for number, pair in enumerate(test["pairs"] or [None]):
            lead = first if number == 0 else ["", "", "", "", ""]
            tail = ["-"] * 5 if pair is None else [f"{pair['a']} vs {pair['b']}", f"{pair['statistic']:g}", f"{pair['p']:.3f}",
                                                    f"{pair['p_holm']:.3f}", f"{pair['rank_biserial']:+.2f}"]  # fmt: skip
            lines.append("| " + " | ".join(lead + tail) + " |")
    return lines


def render_report(study: StudyFolder, summary: dict[str, Any]) -> str:
    """report.md for `summary` (`results.summarise`) of `study`."""
    protocol = study.protocol
    conditions = protocol.conditions
    items = {item.key: item.label for item in protocol.questionnaire} | {"raw-tlx": "raw NASA-TLX"}
    who = "SIMULATED participants" if study.simulated else "participants"
    count = summary["participants"]
    lines = [f"# {protocol.name}: study report" + (" (simulated participants)" if study.simulated else ""), ""]
    if study.simulated:
        lines += [f"All participants are simulated users (`--users {study.info.get('users')}`); their questionnaire answers come from the "
                  "documented rule over their measured effort (`lilac_robot/study/simulate.py`), not from people.", ""]  # fmt: skip
    lines += [
        f"- {who}: {count['enrolled']} enrolled, {count['finished']} finished, {count['planned']} planned",
        f"- conditions: {', '.join(conditions)}, order {protocol.order} (seed {protocol.seed})",
        f"- tasks per participant: {protocol.tasks_per_participant} from {', '.join(protocol.tasks)}; scenes: {', '.join(protocol.scenes)}",
        f"- practice {protocol.practice_s:g} s per condition; {protocol.trials_per_condition} trial(s) per task and scene, at most {protocol.trial_s:g} s each",
        "",
        "Values are per participant (the mean over their trials of a condition), then mean (SD) over participants. "
        "Time counts every trial, failures at the time they ended. Input jerk: `lilac_robot/evaluation/metrics.py`.",
        "",
        "## Per condition", "",
        "| measure | " + " | ".join(conditions) + " |", "|" + "---|" * (len(conditions) + 1),
    ]  # fmt: skip
    for measure in TRIAL_MEASURES:
        lines.append(f"| {MEASURE_LABELS[measure]} | " + " | ".join(_mean_sd(summary["conditions"][c][measure]) for c in conditions) + " |")
    for key in rated_items(protocol.questionnaire):
        lines.append(f"| {items[key]} | " + " | ".join(_mean_sd(summary["conditions"][c]["questionnaire"][key]) for c in conditions) + " |")
    lines += [
        "", "## Paired tests", "",
        "Participants who finished every condition. Friedman across conditions (with Kendall's W), then two-sided Wilcoxon "
        "signed-rank tests of every pair, Holm-corrected per measure; r is the matched-pairs rank-biserial correlation "
        "(positive: the first condition of the pair is higher). See `lilac_robot/study/stats.py`.", "",
    ]  # fmt: skip
    lines += _tests_table(summary, list(TRIAL_MEASURES) + list(rated_items(protocol.questionnaire)), MEASURE_LABELS | items)
    lines += [
        "",
        "## Figure",
        "",
        f"![Fig. 4]({FIGURE_FILE})",
        "",
        "Every trial: `trials.csv`; every answer: `answers.csv`; numbers: `stats.json`.",
        "",
    ]
    return "\n".join(lines)


def check_report_output(out: Path, study_path: Path) -> None:
    """Refuse, before reading anything, an --out that exists or overlaps the study folder."""
    check_output_folder(Path(out), REPORT_KIND, inputs=[Path(study_path)])


def write_report(study: StudyFolder, out: Path) -> dict[str, Any]:
    """Write DIR (module docstring) for `study`; returns the stats.json object."""
    summary = summarise(study)
    if not any(summary["values"][measure] for measure in TRIAL_MEASURES):
        raise UserInputError(f"{study.path} has no participant with a finished condition yet; run lilac study run or simulate first")
    with atomic_directory(Path(out), REPORT_KIND, inputs=[study.path]) as staging:
        write_json_atomic(staging / "stats.json", summary)
        write_text_atomic(staging / "trials.csv", _csv(trial_rows(study), TRIAL_COLUMNS))
        write_text_atomic(staging / "answers.csv", _csv(answer_rows(study), ANSWER_COLUMNS))
        plot_study(
            staging / FIGURE_FILE,
            study.protocol.conditions,
            study.protocol.questionnaire,
            summary["values"],
            study.protocol.name,
            study.simulated,
        )
        write_text_atomic(staging / "report.md", render_report(study, summary))
    return summary
