"""`lilac study simulate | status | report` end to end, through the real CLI: tiny LILAC and LILA runs
trained here on synthetic episodes (the real sentence encoder), MuJoCo episodes on the real session
loop with simulated population users, real session logs; then a real `lilac study simulate`
subprocess SIGKILLed mid-trial and resumed.

The trained models are tiny (1 epoch, hidden 16), so their users rarely succeed: what is tested is
the pipeline and the bookkeeping, not LILAC's advantage.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.cli import main
from lilac_robot.evaluation.metrics import input_jerk
from lilac_robot.intents import TASK_IDS
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.study.protocol import parse_protocol
from lilac_robot.study.questionnaire import TLX_KEYS, coerce_answers
from lilac_robot.study.simulate import simulated_answers
from lilac_robot.teleop.log import read_session_log

PROTOCOL = """\
[study]
name = "rehearsal"
participants = 5
conditions = ["lilac", "lila", "endeff"]
order = "latin-square"
seed = 3
practice_seconds = 1.5
trial_seconds = 3
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study-runs")
    episodes = list(synthetic_episodes(0, per_task=2, per_correction=1, steps=10))
    for model in ("lilac", "lila"):
        train(episodes, TrainConfig(model=model, epochs=1, hidden_dim=16), root / model, progress=False)
    return root


@pytest.fixture(scope="module")
def simulated_study(runs: Path, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study")
    (root / "protocol.toml").write_text(PROTOCOL, encoding="utf-8")
    code = main(["study", "simulate", str(root / "protocol.toml"), "--users", "population", "--participants", "5",
                 "--out", str(root / "study"), "--run", str(runs)])  # fmt: skip
    assert code == 0
    return root / "study"


def _trial_from_log(path: Path, rate_hz: float) -> dict:
    """A trial's figures recomputed from its session log alone (not from the study's records)."""
    log = read_session_log(path)
    commanded = [s for s in log.steps if s["command"] is not None]
    z = np.asarray([s["input"]["z"] for s in commanded], dtype=float).reshape(-1, 2)
    return {
        "success": bool(log.end["task"]["success"]),
        "time_s": commanded[-1]["next_time_s"] - log.steps[0]["observation"]["time_s"],
        "input_jerk": input_jerk(z, rate_hz),
        "corrections": sum(1 for s in log.steps if s["parse"] and s["input"]["utterance"] and s["parse"]["accepted"]
                           and s["parse"]["intent"] not in (*TASK_IDS, "stop", None)),
        "mode_switches": sum(1 for s in log.steps if s["input"]["cycle_mode"]),
        "header": log.header,
    }  # fmt: skip


def test_simulated_study_report_equals_what_its_logs_give(simulated_study: Path, tmp_path: Path, capsys) -> None:
    protocol = parse_protocol(PROTOCOL, "test")
    study = simulated_study
    assert json.loads((study / "study.json").read_text())["simulated"] is True

    # Recompute every participant's per-condition values from the logs and the questionnaire records.
    expected: dict[str, dict[str, list[float]]] = {}
    orders = []
    for participant in sorted((study / "participants").iterdir()):
        info = json.loads((participant / "participant.json").read_text())
        assert info["simulated"] is True and info["id"].startswith("sim-")
        orders.append(tuple(info["order"]))
        for position, condition in enumerate(info["order"], start=1):
            folder = participant / f"{position}-{condition}"
            trial_logs = sorted(folder.glob("trial-*.jsonl"))
            assert len(trial_logs) == 1 and trial_logs[0].name.startswith(f"trial-{info['tasks'][0]}-nominal-1")
            practice = json.loads((folder / "practice.json").read_text())
            assert practice["ended_by"] == "time" and practice["practice_s"] == pytest.approx(1.5, abs=0.11)
            for name in practice["episodes"]:
                assert read_session_log(participant / f"{name}.jsonl").header["study"]["kind"] == "practice"
            trials = [_trial_from_log(path, protocol.control_rate_hz) for path in trial_logs]
            assert all(
                t["header"]["study"]["simulated"]
                and t["header"]["controller"] == condition
                and t["header"]["study"]["participant"] == info["id"]
                for t in trials
            )
            answers = json.loads((folder / "questionnaire.json").read_text())
            assert answers["answered_by"] == "simulated rule"
            # The answers are the documented rule applied to the effort measured in the logs.
            rule_input = [{"success": t["success"], "measures": t} for t in trials]
            assert answers["answers"] == coerce_answers(
                protocol.questionnaire, simulated_answers(protocol.questionnaire, rule_input, protocol.trial_s)
            )
            assert answers["scores"]["raw-tlx"] == pytest.approx(np.mean([answers["answers"][k] for k in TLX_KEYS]))
            values = expected.setdefault(condition, {})
            for measure in ("success", "time_s", "input_jerk"):
                values.setdefault(measure, []).append(float(np.mean([float(t[measure]) for t in trials])))
            for key, answer in answers["answers"].items():
                values.setdefault(key, []).append(float(answer))
    assert len(orders) == 5 and len(set(orders)) == 5  # Latin square rows 0..4 of the six for three conditions

    assert main(["study", "status", str(study)]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["participants_done"] == [f"sim-0{i}" for i in range(1, 6)] and status["trials_left"] == 0 and status["simulated"]

    out = tmp_path / "report"
    assert main(["study", "report", str(study), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} >= {"report.md", "fig4.png", "stats.json", "trials.csv", "answers.csv"}
    stats = json.loads((out / "stats.json").read_text())
    assert stats["simulated"] is True and stats["participants"]["finished"] == 5
    for condition, values in expected.items():
        summary = stats["conditions"][condition]
        for measure in ("success", "time_s", "input_jerk"):
            assert summary[measure]["mean"] == pytest.approx(np.mean(values[measure]), rel=1e-12) and summary[measure]["n"] == 5
        for key, item in summary["questionnaire"].items():
            if key != "raw-tlx":
                assert item["mean"] == pytest.approx(np.mean(values[key]), rel=1e-12)
    for measure in ("success", "time_s", "input_jerk", "preference", "raw-tlx"):
        test = stats["tests"][measure]
        assert test["n"] == 5 and test["friedman"] is not None and len(test["pairs"]) == 3
        assert all(pair["p"] <= pair["p_holm"] <= 1 for pair in test["pairs"])

    with open(out / "trials.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 15 and {row["simulated"] for row in rows} == {"True"}
    with open(out / "answers.csv", newline="") as handle:
        answers = list(csv.DictReader(handle))
    assert len(answers) == 15 * (len(protocol.questionnaire) + 1)
    report = (out / "report.md").read_text()
    assert "simulated participants" in report and "![Fig. 4](fig4.png)" in report

    # The report never replaces a folder; the study folder is never an output.
    assert main(["study", "report", str(study), "--out", str(out)]) == 2
    assert main(["study", "report", str(study), "--out", str(study / "participants")]) == 2


def test_a_resumed_study_of_another_protocol_or_kind_is_refused(simulated_study: Path, runs: Path, tmp_path: Path, capsys) -> None:
    other = tmp_path / "other.toml"
    other.write_text(PROTOCOL.replace("seed = 3", "seed = 4"), encoding="utf-8")
    before = sorted(str(p) for p in simulated_study.rglob("*"))
    assert main(["study", "simulate", str(other), "--out", str(simulated_study), "--run", str(runs)]) == 2
    assert "another protocol" in capsys.readouterr().err
    (tmp_path / "same.toml").write_text(PROTOCOL, encoding="utf-8")
    assert (
        main(["study", "run", str(tmp_path / "same.toml"), "--participant", "P01", "--out", str(simulated_study), "--run", str(runs)]) == 2
    )
    assert "simulated participants" in capsys.readouterr().err
    assert sorted(str(p) for p in simulated_study.rglob("*")) == before


def _records(study: Path) -> dict[str, bytes]:
    return {str(p.relative_to(study)): p.read_bytes() for p in (study / "participants").rglob("*.json")}


def test_a_killed_study_resumes_at_the_next_unfinished_trial(tmp_path: Path) -> None:
    """A real `lilac study simulate` is SIGKILLed while a trial's log is being written; the rerun
    keeps every finished record byte for byte, sets the torn log aside and redoes only that trial."""
    protocol = tmp_path / "protocol.toml"
    protocol.write_text(
        '[study]\nparticipants = 2\nconditions = ["endeff"]\npractice_seconds = 0\ntrials_per_condition = 3\ntrial_seconds = 15\n',
        encoding="utf-8",
    )
    study = tmp_path / "study"
    command = [sys.executable, "-m", "lilac_robot.cli", "study", "simulate", str(protocol), "--out", str(study)]
    env = dict(os.environ, MUJOCO_GL="egl", HF_HUB_OFFLINE="1")
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    victim = None
    try:
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline and process.poll() is None:
            for log in study.glob("participants/sim-01/1-endeff/trial-*-2.jsonl"):  # the second trial, mid-way
                if not log.with_suffix(".json").exists() and log.read_text().count("\n") >= 30:
                    victim = log
            time.sleep(0.005)
        assert victim is not None, f"the second trial never got under way: {process.stderr.read() if process.poll() is not None else ''}"
        process.send_signal(signal.SIGKILL)
        process.wait(30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    finished = _records(study)
    first_trial = victim.parent / (victim.name[: -len("2.jsonl")] + "1.json")
    assert sorted(finished) == [str(first_trial.relative_to(study)), "participants/sim-01/participant.json"]
    assert read_session_log(victim).end is None  # killed mid-trial: no end record

    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    after = _records(study)
    assert all(after[name] == content for name, content in finished.items())  # nothing finished was lost or rewritten
    trials = sorted(name for name in after if "/trial-" in name)
    assert len(trials) == 6 and len(set(trials)) == 6  # 2 participants x 3 trials, each exactly once
    aborted = list((study / "participants" / "sim-01" / "aborted").iterdir())
    assert len(aborted) == 1 and read_session_log(aborted[0]).end is None  # the torn log is kept aside, never scored
    redone = read_session_log(victim)
    assert redone.end is not None and redone.end["outcome"] in ("done", "max-steps", "stopped")
    assert (
        result.stderr.count("/trial-") == 5
    )  # the rerun ran only the trials without a record: the victim, one more of sim-01, sim-02's three
