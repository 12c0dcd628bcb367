"""`lilac sweep SPEC --out DIR`: the generate -> train -> evaluate pipeline, resuming after SIGKILL
without redoing finished cells, and SPEC refusals.

Real components: the real command line in a subprocess killed with SIGKILL, MuJoCo episodes with
simulated users, the scripted expert's data generation, training with the real sentence encoder.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lilac_robot.cli import main

ENDEFF_SPEC = """
[sweep]
tasks = ["pick-banana"]
episodes = 1

[grid]
methods = ["endeff"]
conditions = ["nominal", "shifted"]
users = ["oracle", "population"]
"""

PIPELINE_SPEC = """
[sweep]
tasks = ["pick-banana"]
episodes = 1

[grid]
demos_per_task = [1]
methods = ["lilac", "endeff"]
seeds = [0, 1]

[generate]
corrections_per_intent = 1
utterances_per_episode = 2

[train]
epochs = 2
hidden_dim = 16
"""


def _markers(out: Path) -> dict[str, tuple[int, int]]:
    """Finished cells: their markers' identity. A hidden staging folder holds its cell.json before the
    rename that finishes the cell, so a kill in between leaves a marker that does not count."""
    markers = (p for p in (out / "cells").glob("*/cell.json") if not p.parent.name.startswith("."))
    return {p.parent.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in markers}


def test_a_killed_sweep_resumes_without_redoing_finished_cells(tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(ENDEFF_SPEC)
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "lilac_robot.cli", "sweep", str(spec), "--out", str(out), "--workers", "1"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while len(_markers(out)) < 1 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.2)
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the sweep and its episode workers: our own process group
        process.wait()
    before = _markers(out)
    assert 1 <= len(before) < 4, f"the sweep should have been killed mid-way, found {len(before)} finished cells"

    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert f"4 cells (4 grid points), {len(before)} already finished" in result.stdout
    assert result.stdout.count("(finished before, reused)") == len(before)
    after = _markers(out)
    assert len(after) == 4
    assert {key: after[key] for key in before} == before  # the finished cells were not written again
    document = json.loads((out / "sweep.json").read_text())
    assert document["swept_axes"] == ["conditions", "users"] and len(document["rows"]) == 4
    assert {(r["conditions"], r["users"]) for r in document["rows"]} == {
        (c, u) for c in ("nominal", "shifted") for u in ("oracle", "population")
    }
    assert (out / "sweep_conditions.png").stat().st_size > 0 and (out / "sweep_users.png").stat().st_size > 0
    assert "| endeff |" in (out / "sweep.md").read_text()
    assert not [p for p in out.rglob(".*") if p.name.endswith((".tmp", ".partial"))], "temporaries left behind"


def test_the_pipeline_generates_trains_and_evaluates_each_cell_once(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(PIPELINE_SPEC)
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    # endeff needs no data: its two grid points (seeds 0 and 1) share one cell.
    assert "3 cells (4 grid points), 0 already finished" in printed
    assert sorted(p.name for p in (out / "data").iterdir()) == ["demos1_seed0", "demos1_seed1"]
    for seed in (0, 1):
        run = out / "runs" / f"demos1_rounds0_seed{seed}" / "lilac"
        assert json.loads((run / "metrics.json").read_text())["status"] == "complete"
        assert json.loads((run / "config.json").read_text())["train"]["seed"] == seed
        cell = json.loads((out / "cells" / f"lilac_nominal_oracle_demos1_rounds0_seed{seed}" / "cell.json").read_text())
        assert cell["run"] == str(run.relative_to(out)) and 0.0 <= cell["success_rate"] <= 1.0
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r["cell"] for r in rows if r["methods"] == "endeff"] == ["endeff_nominal_oracle"] * 2
    assert [r["pipeline_s"] for r in rows if r["methods"] == "endeff"] == [None, None]  # no data, no training
    assert all(r["pipeline_s"] > 0 for r in rows if r["methods"] == "lilac")
    assert main(["sweep", str(spec), "--out", str(out)]) == 0  # everything finished: nothing runs again
    assert "3 cells (4 grid points), 3 already finished" in capsys.readouterr().out


def test_aggregation_rounds_aggregate_with_the_lila_run_and_train_on_the_result(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(
        PIPELINE_SPEC.replace('methods = ["lilac", "endeff"]\nseeds = [0, 1]', 'methods = ["lilac"]\naggregation_rounds = [1]')
        + '\n[aggregate]\nrollouts_per_task = 1\nusers = ["oracle"]\n'
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    aggregated = out / "data" / "demos1_seed0_rounds1"
    manifest = json.loads((aggregated / "dataset.json").read_text())
    assert manifest["aggregation"]["run"] == str(out / "runs" / "demos1_rounds0_seed0" / "lila")
    assert [r["rollouts"] for r in manifest["aggregation"]["rounds"]] == [1]
    run = out / "runs" / "demos1_rounds1_seed0" / "lilac"
    assert json.loads((run / "config.json").read_text())["dataset"] == str(aggregated)
    assert (out / "cells" / "lilac_nominal_oracle_demos1_rounds1_seed0" / "cell.json").is_file()
    # The scaling table's cost column: every stage this sweep built is timed, and a cell's pipeline
    # time is generation + the LILA run aggregation rolled out + aggregation + its own training.
    timings = json.loads((out / "timings.json").read_text())
    stages = ["data/demos1_seed0", "runs/demos1_rounds0_seed0/lila", "data/demos1_seed0_rounds1", "runs/demos1_rounds1_seed0/lilac"]
    assert sorted(timings) == sorted(stages) and all(timings[s] > 0 for s in stages)
    [row] = json.loads((out / "sweep.json").read_text())["rows"]
    assert row["pipeline_s"] == pytest.approx(sum(timings[s] for s in stages), abs=0.15)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ('[aggregate]\nusers = ["experts"]\n', "unknown user group 'experts'"),
        ("[aggregate]\nrollouts_per_task = 0\n", "--rollouts must be from 1"),
        ('[grid]\nmethods = ["lilac", "telepathy"]\n', "holds 'telepathy'; choose from"),
        ("[grid]\ndemos_per_task = 5\n", "must be a non-empty list"),
        ("[grid]\nspeed = [1]\n", "unknown key 'speed'"),
        ("[train]\nepochs = 0\n", "--epochs must be a whole number from 1"),
        ('[sweep]\ntasks = ["fly"]\n', "[sweep] tasks must be"),
        ("[grid\n", "is not valid TOML"),
    ],
)
def test_bad_specs_are_refused_in_one_sentence_before_anything_is_written(spec: str, message: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / "spec.toml"
    path.write_text(spec)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_an_existing_folder_is_resumed_only_for_its_own_spec(tmp_path: Path, capsys) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(ENDEFF_SPEC)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["sweep", str(spec), "--out", str(foreign)]) == 2
    assert "is not a sweep folder" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "sweep.toml").write_text(PIPELINE_SPEC)
    assert main(["sweep", str(spec), "--out", str(other)]) == 2
    assert "holds a sweep of another SPEC" in capsys.readouterr().err
