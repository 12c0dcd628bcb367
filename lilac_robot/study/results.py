# Exercised by tests/test_study_simulated.py
"""A study's results from its records: every trial and answer as rows, per-participant values, statistics.

Rows. `trial_rows`: one per recorded trial (participant, position, condition, task, scene, trial
number, seed, success, failure cause, time, input jerk, corrections, mode switches, utterances,
who scored it, its log). `answer_rows`: one per questionnaire answer (participant, position,
condition, item, answer), the derived `raw-tlx` included. Practice is logged but never scored, so
it appears in neither.

Per-participant values (`participant_values`): for every measure and participant, one value per
condition that participant finished: the mean over their trials of that condition of success (a
rate, 0..1), time_s (all trials: a failure counts its time) and input_jerk; and each numeric
questionnaire answer. A participant's condition counts once its questionnaire is recorded, so a
half-done condition never enters the statistics.

Summary (`summarise`, written as stats.json): per condition the mean and standard deviation over
participants of every measure (and n), and per measure the paired tests of `study.stats` over the
participants who finished every condition (complete cases).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np

from lilac_robot.study.questionnaire import RAW_TLX, TLX_KEYS, Item
from lilac_robot.study.record import StudyFolder
from lilac_robot.study.stats import compare_conditions

TRIAL_MEASURES: Final[tuple[str, ...]] = ("success", "time_s", "input_jerk")
TRIAL_COLUMNS: Final[tuple[str, ...]] = (
    "participant", "simulated", "position", "condition", "task", "scene", "trial", "seed", "success", "failure_cause",
    "time_s", "input_jerk", "corrections", "mode_switches", "utterances", "scored_by", "log",
)  # fmt: skip
ANSWER_COLUMNS: Final[tuple[str, ...]] = ("participant", "simulated", "position", "condition", "item", "answer", "answered_by")


def rated_items(items: Sequence[Item]) -> tuple[str, ...]:
    """The keys of the numeric questionnaire results: every rating item, then `raw-tlx` when the six subscales were asked."""
    keys = tuple(item.key for item in items if item.scale != "text")
    return keys + ((RAW_TLX,) if set(TLX_KEYS) <= set(keys) else ())


def trial_rows(study: StudyFolder) -> list[dict[str, Any]]:
    """Every recorded trial (module docstring), by participant then schedule order."""
    rows = []
    for participant in study.participants():
        for step in participant.schedule:
            if step.kind != "trial" or not participant.done(step):
                continue
            record = participant.read(step.name)
            m = record["measures"]
            rows.append({
                "participant": participant.id, "simulated": participant.simulated, "position": step.position,
                "condition": step.condition, "task": step.task, "scene": step.scene, "trial": step.number, "seed": record["seed"],
                "success": bool(record["success"]), "failure_cause": record["failure_cause"] or "", "time_s": m["time_s"],
                "input_jerk": m["input_jerk"], "corrections": m["corrections"], "mode_switches": m["mode_switches"],
                "utterances": m["utterances"], "scored_by": record["scored_by"], "log": f"{step.folder}/{record['log']}",
            })  # fmt: skip
    return rows


def answer_rows(study: StudyFolder) -> list[dict[str, Any]]:
    """Every recorded questionnaire answer and derived score (module docstring)."""
    rows = []
    for participant in study.participants():
        for step in participant.schedule:
            if step.kind != "questionnaire" or not participant.done(step):
                continue
            record = participant.read(step.name)
            for item, answer in (record["answers"] | record["scores"]).items():
                rows.append({"participant": participant.id, "simulated": participant.simulated, "position": step.position,
                             "condition": step.condition, "item": item, "answer": answer, "answered_by": record["answered_by"]})  # fmt: skip
    return rows


def participant_values(study: StudyFolder) -> dict[str, dict[str, dict[str, float]]]:
    """{measure: {participant: {condition: value}}} (module docstring)."""
    trials, answers = trial_rows(study), answer_rows(study)
    finished = {(row["participant"], row["condition"]) for row in answers}
    measures = TRIAL_MEASURES + rated_items(study.protocol.questionnaire)
    values: dict[str, dict[str, dict[str, float]]] = {measure: {} for measure in measures}
    for participant, condition in sorted(finished):
        mine = [row for row in trials if row["participant"] == participant and row["condition"] == condition]
        for measure in TRIAL_MEASURES:
            if mine:
                values[measure].setdefault(participant, {})[condition] = float(np.mean([float(row[measure]) for row in mine]))
        for row in answers:
            if row["participant"] == participant and row["condition"] == condition and row["item"] in values:
                values[row["item"]].setdefault(participant, {})[condition] = float(row["answer"])
    return values


def _describe(samples: list[float]) -> dict[str, Any]:
    if not samples:
        return {"n": 0, "mean": None, "sd": None}
    return {"n": len(samples), "mean": float(np.mean(samples)), "sd": float(np.std(samples, ddof=1)) if len(samples) > 1 else None}


def summarise(study: StudyFolder) -> dict[str, Any]:
    """The stats.json object (module docstring)."""
    conditions = study.protocol.conditions
    values = participant_values(study)
    questionnaire_keys = rated_items(study.protocol.questionnaire)
    per_condition: dict[str, Any] = {}
    for condition in conditions:

        def described(measure: str) -> dict[str, Any]:
            return _describe([by[condition] for by in values[measure].values() if condition in by])

        per_condition[condition] = {measure: described(measure) for measure in TRIAL_MEASURES}
        per_condition[condition]["questionnaire"] = {key: described(key) for key in questionnaire_keys}
    tests = {}
    for measure, by_participant in values.items():
        complete = sorted(p for p, by in by_participant.items() if all(c in by for c in conditions))
        matrix = np.asarray([[by_participant[p][c] for c in conditions] for p in complete], dtype=float).reshape(-1, len(conditions))
        tests[measure] = compare_conditions(conditions, matrix) | {"participants": complete}
    participants = study.participants()
    return {
        "study": study.protocol.name, "simulated": study.simulated, "users": study.info.get("users"),
        "participants": {"enrolled": len(participants), "planned": study.protocol.participants,
                         "finished": sum(1 for p in participants if p.next_step() is None)},
        "conditions": per_condition, "tests": tests, "values": values,
    }  # fmt: skip
