# Exercised by tests/test_evaluation_runner.py, tests/test_ray_executor.py
"""The evaluation harness behind `lilac eval`: run the episode grid, write the results folder.

Output folder (written as a whole through `folders.atomic_directory`, kind `RESULTS_KIND`; never
inside one of its runs):

    episodes.jsonl          one `EpisodeRecord` per line, in plan order
    results.json            `aggregate.build_results` (documented there)
    report.md               tables per condition, method and task, linking the figures
    trajectories_<condition>.png, bars_<condition>.png     (`evaluation.figures`)

Episodes run in `workers` freshly spawned processes (each loading the models once), also when
`workers` is 1: a process that has imported other libraries (the CLI's, a test runner's) can differ
in the last floating-point bits, and physics amplifies such bits, so episodes always run in the same
kind of process. Every episode is seeded by its `EpisodeSpec`, so the results do not depend on the
number of workers or on scheduling. `config.executor = "ray"` runs the same workers as Ray actors
(`evaluation.executors`; byte-identical episodes). Ctrl-C stops the workers, writes the folder
from the episodes that finished (with `settings.interrupted = true`) and re-raises.

Limits, checked before anything starts: at most `MAX_EPISODES_PER_CELL` episodes per (method,
task, condition); the finished records must fit the available memory and the output the free disk
(`resources`); workers are capped at min(requested, episodes, usable CPUs), with a note.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.aggregate import build_results
from lilac_robot.evaluation.plan import EpisodeSpec, plan_episodes
from lilac_robot.evaluation.records import EpisodeRecord
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.io import write_json_atomic, write_text_atomic
from lilac_robot.methods import MODEL_METHODS
from lilac_robot.processes import worker_pool
from lilac_robot.resources import cap_workers, require_disk, require_memory

RESULTS_KIND = "evaluation"
MAX_EPISODES_PER_CELL = 10_000
# A finished episode's record, held until the folder is written: up to 601 TCP positions as JSON
# lists (~100 kB in memory at 60 s, 10 Hz); on disk each is at least a few kB of episodes.jsonl.
RECORD_MEMORY_BYTES = 100_000
MIN_RECORD_DISK_BYTES = 2_000


@dataclass(frozen=True)
class EvaluationConfig:
    """Everything `run_evaluation` needs; `run_dirs` maps each model method to its run folder."""

    methods: tuple[str, ...]
    tasks: tuple[str, ...]
    conditions: tuple[str, ...]
    users: str
    episodes: int
    run_dirs: Mapping[str, Path]
    vocabulary_path: Path | None = None
    workers: int = 1
    seed: int = 0
    executor: str = "local"
    address: str | None = None

    def settings(self) -> dict:
        """The JSON-able description of this evaluation stored in results.json."""
        return {
            "methods": list(self.methods),
            "tasks": list(self.tasks),
            "conditions": list(self.conditions),
            "users": self.users,
            "episodes_per_cell": self.episodes,
            "seed": self.seed,
            "workers": self.workers,
            "executor": self.executor,
            "runs": {method: str(path) for method, path in sorted(self.run_dirs.items())},
            "vocabulary": str(self.vocabulary_path) if self.vocabulary_path else "default (lilac_robot/users/vocabulary.json)",
        }


def resolve_method_runs(runs: Sequence[Path], methods: Sequence[str]) -> dict[str, Path]:
    """Map each model method in `methods` to the run among `runs` (or their sub-folders) of that kind.

    A run folder is one with config.json (its kind is the model kind it was trained as); a folder
    without one is searched one level down (e.g. runs/ holding runs/lilac, runs/lila, ...).
    """
    from lilac_robot.models.runs import CONFIG_FILE, load_run, read_config

    found: dict[str, Path] = {}
    for run in runs:
        run = Path(run)
        if not run.is_dir():
            raise UserInputError(f"--runs {run} is not a folder; give run folders written by lilac train")
        candidates = [run] if (run / CONFIG_FILE).is_file() else sorted(p for p in run.iterdir() if (p / CONFIG_FILE).is_file())
        for candidate in candidates:
            kind = str(read_config(candidate).get("model", {}).get("kind"))
            if kind in found and found[kind] != candidate:
                raise UserInputError(f"both {found[kind]} and {candidate} hold a {kind} model; pass only one run per model kind")
            found[kind] = candidate
    missing = [m for m in methods if m in MODEL_METHODS and m not in found]
    if missing:
        raise UserInputError(
            f"no run among --runs holds a {missing[0]} model; train one with lilac train --model {missing[0]} and pass its folder"
        )
    chosen = {m: found[m] for m in methods if m in MODEL_METHODS}
    for method, run_dir in chosen.items():
        load_run(run_dir, (method,))  # every file validated here: a worker that cannot load its run would be respawned forever
    return chosen


# -- worker processes ----------------------------------------------------------------------------
_RUNNER = None


def _initialise_worker(run_dirs: Mapping[str, Path], vocabulary_path: Path | None) -> None:
    global _RUNNER
    import torch

    from lilac_robot.evaluation.runner import EpisodeRunner
    from lilac_robot.users.vocabulary import load_vocabulary

    torch.set_num_threads(1)  # one core per worker: processes, not threads, share the machine
    _RUNNER = EpisodeRunner(run_dirs, load_vocabulary(vocabulary_path))


def _run_in_worker(indexed_spec: tuple[int, EpisodeSpec]) -> tuple[int, dict]:
    index, spec = indexed_spec
    assert _RUNNER is not None
    return index, _RUNNER.run(spec).to_json()


def _run_on_pool(config: EvaluationConfig, specs: Sequence[EpisodeSpec], on_record) -> None:
    """The local executor: `config.workers` spawned processes (`processes.worker_pool`);
    `on_record(index, record JSON)` as episodes finish, in any order."""
    with worker_pool(config.workers, initializer=_initialise_worker, initargs=(dict(config.run_dirs), config.vocabulary_path)) as pool:
        for index, record in pool.imap_unordered(_run_in_worker, enumerate(specs)):
            on_record(index, record)


def run_episodes(config: EvaluationConfig, specs: Sequence[EpisodeSpec], progress: bool = True) -> tuple[list[EpisodeRecord], bool]:
    """Run `specs` on `config.executor`, returning (records of the finished episodes in plan order, interrupted?)."""
    results: dict[int, dict] = {}
    bar = tqdm(total=len(specs), desc="episodes", unit="ep", disable=not progress)
    interrupted = False

    def finished(index: int, record: dict) -> None:
        results[index] = record
        bar.update()

    try:
        if config.executor == "ray":
            from lilac_robot.evaluation.executors import run_on_ray

            run_on_ray(specs, config.run_dirs, config.vocabulary_path, config.workers, config.address, finished)
        else:
            _run_on_pool(config, specs, finished)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return [EpisodeRecord.from_json(results[i]) for i in sorted(results)], interrupted


def write_outputs(directory: Path, records: Sequence[EpisodeRecord], settings: dict) -> dict:
    """Write episodes.jsonl, results.json, figures and report.md into `directory`; return the results."""
    from lilac_robot.evaluation.figures import plot_method_bars, plot_trajectories
    from lilac_robot.evaluation.report import render_report

    results = build_results(records, settings)
    write_text_atomic(directory / "episodes.jsonl", "".join(json.dumps(r.to_json()) + "\n" for r in records))
    write_json_atomic(directory / "results.json", results)
    figures = []
    for condition, body in results["conditions"].items():
        of_condition = [r for r in records if r.condition == condition]
        trajectories, bars = f"trajectories_{condition}.png", f"bars_{condition}.png"
        plot_trajectories(of_condition, directory / trajectories, f"{condition}: end-effector paths (dashed: correction in force)")
        plot_method_bars(body["methods"], directory / bars, f"{condition} ({settings.get('users', '')})")
        figures += [trajectories, bars]
    write_text_atomic(directory / "report.md", render_report(results, figures))
    return results


def require_episode_count(episodes: int) -> None:
    """`UserInputError` unless 1 <= episodes <= `MAX_EPISODES_PER_CELL`."""
    if not 1 <= episodes <= MAX_EPISODES_PER_CELL:
        raise UserInputError(f"--episodes must be from 1 to {MAX_EPISODES_PER_CELL} per method, task and condition, got {episodes}")


def check_evaluation(config: EvaluationConfig, out_dir: Path) -> None:
    """The limits of the module docstring and the output folder, checked before anything starts."""
    require_episode_count(config.episodes)
    check_output_folder(Path(out_dir), RESULTS_KIND, inputs=config.run_dirs.values())
    total = len(config.methods) * len(config.tasks) * len(config.conditions) * config.episodes
    remedy = "run fewer --episodes, methods, tasks or conditions at a time"
    require_memory(total * RECORD_MEMORY_BYTES, f"an evaluation of {total} episodes", remedy)
    require_disk(Path(out_dir).parent, total * MIN_RECORD_DISK_BYTES, f"an evaluation of {total} episodes", remedy)


def run_evaluation(config: EvaluationConfig, out_dir: Path, *, progress: bool = True) -> dict:
    """Plan, run and write one evaluation (see the module docstring); returns results.json's object."""
    check_evaluation(config, out_dir)
    specs = plan_episodes(config.methods, config.tasks, config.conditions, config.users, config.episodes, config.seed)
    if config.executor == "local":  # a Ray cluster's CPUs are not this machine's; run_on_ray caps at the plan
        config = dataclasses.replace(config, workers=cap_workers(config.workers, len(specs)))
    with atomic_directory(Path(out_dir), RESULTS_KIND, inputs=config.run_dirs.values()) as tmp:
        started = time.perf_counter()
        records, interrupted = run_episodes(config, specs, progress)
        settings = config.settings() | {
            "interrupted": interrupted,
            "episodes_run": len(records),
            "episodes_planned": len(specs),
            "wall_time_s": round(time.perf_counter() - started, 1),
        }
        results = write_outputs(tmp, records, settings)
    if interrupted:
        raise KeyboardInterrupt
    return results
