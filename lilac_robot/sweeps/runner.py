# Exercised by tests/test_sweep.py, tests/test_ray_executor.py
"""`lilac sweep SPEC --out DIR`: run a grid of generate -> [aggregate] -> train -> evaluate cells, resumably.

    DIR/
      sweep.toml                       the SPEC (a rerun must give the same one: it resumes)
      data/demos<D>_seed<S>/           a generated dataset, shared by every cell that uses it
      runs/demos<D>_rounds<R>_seed<S>/<method>/   a trained run, shared likewise
      cells/<cell key>/                eval/ (the `lilac eval` folder) and cell.json, the completion marker
      timings.json                     wall seconds of every generation, aggregation and training stage
      sweep.json, sweep.md, sweep_<axis>.png     the table and one plot per swept axis (`sweep_report`)

Every stage's folder appears only when complete: it is built under a hidden temporary sibling and
renamed into place, and cell.json is written inside the cell folder before that rename. So a sweep
killed at any moment (even by SIGKILL) resumes where it stopped: finished datasets, runs and cells
are reused and never recomputed; a half-built one is discarded (its temporary is removed) and
built again. Stages are deterministic (seeded), so a resumed sweep gives the results an
uninterrupted one would.

Evaluations run on the chosen executor (`local` process pool or `ray`, see `executors`); with Ray
one connection serves every cell. Generation and training run on this machine.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final

from lilac_robot.errors import UserInputError
from lilac_robot.sweeps.spec import Cell, SweepSpec
from lilac_robot.folders import atomic_directory
from lilac_robot.io import write_json_atomic, write_text_atomic
from lilac_robot.methods import MODEL_METHODS

SPEC_FILE: Final[str] = "sweep.toml"
SWEEP_KIND: Final[str] = "sweep"
CELL_KIND: Final[str] = "sweep-cell"
CELL_MARKER: Final[str] = "cell.json"
TIMINGS_FILE: Final[str] = "timings.json"


def dataset_folder(demos: int, seed: int, rounds: int = 0) -> Path:
    """DIR-relative folder of the dataset of `demos` per task and `seed`, after `rounds` of aggregation."""
    return Path("data") / (f"demos{demos}_seed{seed}" + (f"_rounds{rounds}" if rounds else ""))


def run_folder(demos: int, rounds: int, seed: int, method: str) -> Path:
    """DIR-relative folder of `method`'s run trained on `dataset_folder(demos, seed, rounds)`."""
    return Path("runs") / f"demos{demos}_rounds{rounds}_seed{seed}" / method


def _fresh(target: Path) -> Path:
    """A clean hidden temporary sibling of `target` for a stage to build in (a killed run's is discarded)."""
    partial = target.with_name(f".{target.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.parent.mkdir(parents=True, exist_ok=True)
    return partial


class SweepRunner:
    """Runs one SPEC in one output folder; `log(line)` reports progress."""

    def __init__(
        self,
        spec: SweepSpec,
        spec_text: str,
        out: Path,
        executor: str = "local",
        workers: int = 2,
        address: str | None = None,
        log: Callable[[str], None] = print,
    ) -> None:
        self.spec, self.spec_text, self.out = spec, spec_text, Path(out)
        self.executor, self.workers, self.address, self.log = executor, workers, address, log
        self._lock: int | None = None
        self._timings: dict[str, float] = {}

    # -- the output folder ---------------------------------------------------------------------
    def open_folder(self) -> None:
        """Create DIR with its SPEC, or check that an existing DIR is this SPEC's sweep (resume);
        then hold DIR/.lock (one sweep per folder) and remove what a killed sweep left half-built."""
        spec_path = self.out / SPEC_FILE
        if self.out.exists():
            if not spec_path.is_file():
                raise UserInputError(f"{self.out} exists and is not a sweep folder; choose a new --out folder")
            if spec_path.read_text(encoding="utf-8") != self.spec_text:
                raise UserInputError(f"{self.out} holds a sweep of another SPEC; resume it with its own {SPEC_FILE} or choose a new --out")
        else:
            with atomic_directory(self.out, SWEEP_KIND) as staging:
                write_text_atomic(staging / SPEC_FILE, self.spec_text)
        self._lock = os.open(self.out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock)
            raise UserInputError(f"another lilac sweep is running in {self.out}; wait for it to finish") from None
        timings = self.out / TIMINGS_FILE
        self._timings = json.loads(timings.read_text(encoding="utf-8")) if timings.is_file() else {}
        # Hidden temporaries of stages (ours: only a sweep writes here, and we hold the lock).
        for folder in (self.out / "cells", self.out / "data", *(self.out / "runs").glob("*"), self.out / "runs"):
            for leftover in folder.glob(".*") if folder.is_dir() else ():
                if leftover.name.endswith((".tmp", ".partial")):
                    shutil.rmtree(leftover, ignore_errors=True)

    # -- stages ----------------------------------------------------------------------------------
    def _finish_stage(self, partial: Path, target: Path, started: float) -> None:
        """Rename a built stage into place and record its wall time (s) in DIR/timings.json."""
        partial.rename(target)
        self._timings[str(target.relative_to(self.out))] = round(time.perf_counter() - started, 1)
        write_json_atomic(self.out / TIMINGS_FILE, self._timings)

    def pipeline_seconds(self, cell: Cell) -> float | None:
        """Wall seconds to build what `cell`'s run needs: generation, aggregation (with the LILA run it
        rolls out) and the cell's own training; None for a method without a run, or when a stage was
        built by something other than this sweep (no timing recorded)."""
        if cell.method not in MODEL_METHODS:
            return None
        demos, rounds, seed = int(cell.demos_per_task or 0), int(cell.aggregation_rounds or 0), int(cell.seed or 0)
        stages = [dataset_folder(demos, seed), run_folder(demos, rounds, seed, cell.method)]
        if rounds:
            stages += [dataset_folder(demos, seed, rounds), run_folder(demos, 0, seed, "lila")]
        needed = {str(stage) for stage in stages}
        known = [self._timings[stage] for stage in needed if stage in self._timings]
        return round(sum(known), 1) if len(known) == len(needed) else None

    def _dataset(self, demos: int, seed: int) -> Path:
        target = self.out / dataset_folder(demos, seed)
        if target.is_dir():
            return target
        from lilac_robot.data.generate import generate_dataset
        from lilac_robot.data.generation_plan import GenerationPlan

        generate = dict(self.spec.generate)
        generate.setdefault("corrections_per_intent", 2 * demos)
        plan = GenerationPlan(tasks=self.spec.tasks, demos_per_task=demos, seed=seed, **generate)
        self.log(f"generating {target.relative_to(self.out)}")
        started, partial = time.perf_counter(), _fresh(target)
        generate_dataset(plan, partial, workers=self.workers or None, progress=False)
        self._finish_stage(partial, target, started)
        return target

    def _aggregated(self, demos: int, rounds: int, seed: int) -> Path:
        """The dataset after `rounds` rounds of `lilac data aggregate`, rolling out the LILA run trained
        on `dataset` (the instruction space is what aggregation improves; every method then trains
        on the same aggregated data)."""
        dataset = self._dataset(demos, seed)
        if rounds == 0:
            return dataset
        target = self.out / dataset_folder(demos, seed, rounds)
        if target.is_dir():
            return target
        from lilac_robot.aggregation.rounds import AggregationPlan, aggregate_dataset

        base = self._trained(dataset, "lila", self.out / run_folder(demos, 0, seed, "lila"), seed)
        plan = AggregationPlan(rounds=rounds, tasks=self.spec.tasks, seed=seed, **self.spec.aggregate)
        self.log(f"aggregating {target.relative_to(self.out)}")
        started, partial = time.perf_counter(), _fresh(target)
        aggregate_dataset(dataset, base, plan, partial, workers=self.workers or None, progress=False)
        self._finish_stage(partial, target, started)
        return target

    def _trained(self, dataset: Path, method: str, target: Path, seed: int) -> Path:
        """The run of `method` on `dataset` at `target`, trained now unless a finished one is there."""
        if target.is_dir():
            return target
        from lilac_robot.data.dataset import read_episodes
        from lilac_robot.models.training import TrainConfig, train

        config = TrainConfig(model=method, seed=seed, **self.spec.train)
        self.log(f"training {target.relative_to(self.out)}")
        started, partial = time.perf_counter(), _fresh(target)
        train(read_episodes(dataset), config, partial, dataset_name=str(dataset), progress=False, inputs=[dataset])
        self._finish_stage(partial, target, started)
        return target

    def _evaluate(self, cell: Cell, run: Path | None) -> dict[str, Any]:
        from lilac_robot.evaluation.harness import EvaluationConfig, run_evaluation

        target = self.out / "cells" / cell.key
        marker = target / CELL_MARKER
        if marker.is_file():
            return json.loads(marker.read_text(encoding="utf-8"))
        target.parent.mkdir(parents=True, exist_ok=True)
        config = EvaluationConfig(
            methods=(cell.method,),
            tasks=self.spec.tasks,
            conditions=(cell.condition,),
            users=cell.users,
            episodes=self.spec.episodes,
            run_dirs={cell.method: run} if run else {},
            workers=self.workers,
            seed=self.spec.eval_seed,
            executor=self.executor,
            address=None,
        )
        started = time.perf_counter()
        with atomic_directory(target, CELL_KIND, inputs=[run] if run else ()) as staging:
            results = run_evaluation(config, staging / "eval", progress=False)
            summary = results["conditions"][cell.condition]["methods"][cell.method]
            record = {
                "cell": cell.key,
                **asdict(cell),
                "run": str(run.relative_to(self.out)) if run else None,
                "wall_time_s": round(time.perf_counter() - started, 1),
                **{k: summary[k] for k in ("success_rate", "success_ci", "time_s", "corrections", "mode_switches", "input_jerk")},
            }
            write_json_atomic(staging / CELL_MARKER, record)
        return record

    def cell(self, cell: Cell) -> dict[str, Any]:
        """Run (or reuse) one cell through generate -> [aggregate] -> train -> evaluate."""
        run = None
        if cell.method in MODEL_METHODS:
            demos, rounds, seed = int(cell.demos_per_task or 0), int(cell.aggregation_rounds or 0), int(cell.seed or 0)
            dataset = self._aggregated(demos, rounds, seed)
            run = self._trained(dataset, cell.method, self.out / run_folder(demos, rounds, seed, cell.method), seed)
        return self._evaluate(cell, run)

    # -- the whole grid --------------------------------------------------------------------------
    @contextlib.contextmanager
    def _executor_session(self) -> Iterator[None]:
        if self.executor != "ray":
            yield
            return
        from lilac_robot.evaluation.executors import ray_session

        with ray_session(self.address, self.workers):
            yield

    def run(self) -> dict[str, Any]:
        """Run every cell not yet finished, then write sweep.json, sweep.md and the plots; returns sweep.json."""
        self.open_folder()
        try:
            return self._run_cells()
        finally:
            if self._lock is not None:
                os.close(self._lock)
                self._lock = None

    def _run_cells(self) -> dict[str, Any]:
        from lilac_robot.sweeps.report import write_report

        points = self.spec.grid()
        cells = list(dict.fromkeys(SweepSpec.cell_of(point) for point in points))
        finished = sum((self.out / "cells" / c.key / CELL_MARKER).is_file() for c in cells)
        self.log(f"{len(cells)} cells ({len(points)} grid points), {finished} already finished")
        records: dict[str, dict] = {}
        with self._executor_session():
            for number, cell in enumerate(cells, start=1):
                was_done = (self.out / "cells" / cell.key / CELL_MARKER).is_file()
                records[cell.key] = self.cell(cell)
                self.log(
                    f"cell {number}/{len(cells)} {cell.key}: success {records[cell.key]['success_rate']:.2f}"
                    + (" (finished before, reused)" if was_done else "")
                )
        rows = [
            point
            | {"cell": SweepSpec.cell_of(point).key}
            | {k: records[SweepSpec.cell_of(point).key][k] for k in ("success_rate", "success_ci", "time_s", "corrections", "input_jerk")}
            | {"pipeline_s": self.pipeline_seconds(SweepSpec.cell_of(point))}
            for point in points
        ]
        return write_report(self.out, self.spec, rows)
