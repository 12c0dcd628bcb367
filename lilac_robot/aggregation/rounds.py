# Exercised by tests/test_aggregation.py
"""Rounds of data aggregation: roll out, label, add, retrain (`lilac data aggregate`).

For rounds r = 1 .. R, with D_0 the input dataset and M_1 the input run:

    rollouts_r = for each task, N rollouts of M_r (`aggregation.rollout`): scene seed and user drawn
                 from (plan seed, r, task, i); users cycle through `AggregationPlan.users` (oracle, the
                 population's five profiles in turn, ...) so the states are those of precise and of
                 imperfect drivers; scenes from `AggregationPlan.condition`
    D_r        = D_{r-1} + the labelled rollouts_r
    M_{r+1}    = `lilac train` of M_1's model kind and settings on D_r      (for r < R)

and D_R is written as a new dataset. The runs M_2 .. M_R live in the staging folder and are deleted;
train what you need on D_R (LILA and LILAC on the same data keeps the comparison fair). The
manifest records the plan and one report per round (`RoundReport`). The output folder appears
only when every round has finished (`folders.atomic_directory`); a killed run leaves nothing that
loads.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from tqdm import tqdm

from lilac_robot.aggregation.rollout import USER_METHOD, AggregationRunner, LabelledRollout
from lilac_robot.data.annotations import load_phrasings
from lilac_robot.data.dataset import DATASET_KIND, MANIFEST_NAME, EpisodeWriter, read_episodes, read_manifest
from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import USER_GROUP_NAMES, EpisodeSpec
from lilac_robot.folders import atomic_directory
from lilac_robot.intents import TASK_IDS
from lilac_robot.io import write_json_atomic
from lilac_robot.models.networks import LATENT_KINDS
from lilac_robot.models.runs import load_run
from lilac_robot.models.training import TrainConfig, train
from lilac_robot.processes import ordered_map
from lilac_robot.resources import cap_workers
from lilac_robot.users.profiles import USER_GROUPS
from lilac_robot.users.vocabulary import Vocabulary
from lilac_robot.world.layout import CONDITIONS

MAX_ROUNDS: Final[int] = 20
MAX_ROLLOUTS_PER_TASK: Final[int] = 1000
DEFAULT_ROUNDS: Final[int] = 3
DEFAULT_ROLLOUTS_PER_TASK: Final[int] = 10
DEFAULT_USERS: Final[tuple[str, ...]] = ("oracle", "population")
DESCRIPTION: Final[str] = "demonstrations aggregated with expert-labelled rollouts (lilac data aggregate)"


@dataclass(frozen=True)
class AggregationPlan:
    """What `aggregate_dataset` rolls out (module docstring)."""

    rounds: int = DEFAULT_ROUNDS
    rollouts_per_task: int = DEFAULT_ROLLOUTS_PER_TASK
    users: tuple[str, ...] = DEFAULT_USERS
    tasks: tuple[str, ...] = TASK_IDS
    condition: str = "nominal"
    seed: int = 0

    def validate(self) -> None:
        """One sentence per bad setting."""
        if not 1 <= self.rounds <= MAX_ROUNDS:
            raise UserInputError(f"--rounds must be from 1 to {MAX_ROUNDS}, got {self.rounds}")
        if not 1 <= self.rollouts_per_task <= MAX_ROLLOUTS_PER_TASK:
            raise UserInputError(f"--rollouts must be from 1 to {MAX_ROLLOUTS_PER_TASK} per task and round, got {self.rollouts_per_task}")
        unknown = [u for u in self.users if u not in USER_GROUP_NAMES]
        if unknown or not self.users:
            raise UserInputError(
                f"unknown user group {unknown[0] if unknown else ''!r}; choose a comma list of: {', '.join(USER_GROUP_NAMES)}"
            )
        if self.condition not in CONDITIONS:
            raise UserInputError(f"unknown scene condition {self.condition!r}; choose one of: {', '.join(CONDITIONS)}")

    def specs(self, round_index: int) -> list[EpisodeSpec]:
        """The rollouts of round `round_index` (1-based), task by task."""
        specs = []
        for task_index, task in enumerate(self.tasks):
            for i in range(self.rollouts_per_task):
                group = self.users[i % len(self.users)]
                profile_index = (i // len(self.users)) % len(USER_GROUPS[group])
                seed = int(np.random.SeedSequence([self.seed, round_index, TASK_IDS.index(task), i]).generate_state(1)[0])
                specs.append(EpisodeSpec(USER_METHOD, task, self.condition, group, profile_index, seed))
        return specs


@dataclass(frozen=True)
class RoundReport:
    """One round: its rollouts' success without and with the expert's help, and the effort it cost."""

    round: int
    rollouts: int
    unaided_success_rate: float
    assisted_success_rate: float
    takeovers_per_rollout: float
    relabelled_steps: int
    takeover_steps: int
    rollout_s: float
    train_s: float
    per_task_unaided: dict[str, float]


# -- worker processes ------------------------------------------------------------------------------
_RUNNER: AggregationRunner | None = None


def _initialise(run_dir: Path, kind: str, control_rate_hz: float) -> None:
    global _RUNNER
    import torch

    torch.set_num_threads(1)  # one core per worker: processes, not threads, share the machine
    phrasings = load_phrasings()
    vocabulary = Vocabulary(phrasings={k: tuple(v) for k, v in phrasings.items()}, ambiguous={})
    _RUNNER = AggregationRunner(run_dir, kind, vocabulary, phrasings, control_rate_hz)


def _rollout(spec: EpisodeSpec) -> LabelledRollout:
    assert _RUNNER is not None
    return _RUNNER.run_labelled(spec)


def _rollouts(run_dir: Path, kind: str, control_rate_hz: float, specs: list[EpisodeSpec], workers: int) -> Iterator[LabelledRollout]:
    yield from ordered_map(_rollout, specs, workers=workers, initializer=_initialise, initargs=(run_dir, kind, control_rate_hz))


# -- the rounds ------------------------------------------------------------------------------------
def _report(round_index: int, rollouts: list[LabelledRollout], rollout_s: float, train_s: float) -> RoundReport:
    steps = sum(r.episode.num_steps for r in rollouts)
    taken = sum(int(r.episode.intervened.sum()) for r in rollouts)
    tasks = sorted({r.record.task for r in rollouts}, key=TASK_IDS.index)
    per_task = {t: float(np.mean([r.unaided_success for r in rollouts if r.record.task == t])) for t in tasks}
    return RoundReport(
        round=round_index,
        rollouts=len(rollouts),
        unaided_success_rate=float(np.mean([r.unaided_success for r in rollouts])),
        assisted_success_rate=float(np.mean([r.record.success for r in rollouts])),
        takeovers_per_rollout=float(np.mean([r.takeovers for r in rollouts])),
        relabelled_steps=steps,
        takeover_steps=taken,
        rollout_s=rollout_s,
        train_s=train_s,
        per_task_unaided=per_task,
    )


def _train_config(run_dir: Path) -> tuple[str, TrainConfig, float]:
    """(model kind, training settings, control rate) of the run to roll out; one sentence if unusable."""
    run = load_run(run_dir, LATENT_KINDS)
    try:
        config = TrainConfig(**run.config["train"])
    except (KeyError, TypeError) as error:
        raise UserInputError(f"{run_dir} holds no usable training settings ({error}); retrain it with lilac train") from None
    if run.config.get("action_space") != "ee-delta":
        raise UserInputError(f"{run_dir} is trained on {run.config.get('action_space')} actions; aggregation rolls out ee-delta runs")
    return run.kind, config, float(run.config["control_rate_hz"])


def aggregate_dataset(
    data_dir: Path, run_dir: Path, plan: AggregationPlan, out_dir: Path, *, workers: int | None = None, progress: bool = True
) -> dict[str, Any]:
    """Run the rounds of the module docstring and write D_R to the new folder `out_dir`; returns
    {"episodes": total, "aggregated": added, "rounds": [RoundReport as dict, ...]}."""
    plan.validate()
    data_dir, run_dir, out_dir = Path(data_dir), Path(run_dir), Path(out_dir)
    manifest = read_manifest(data_dir)
    episodes: list[Episode] = read_episodes(data_dir)
    kind, config, control_rate_hz = _train_config(run_dir)
    workers = cap_workers(workers, plan.rollouts_per_task * len(plan.tasks))
    reports: list[RoundReport] = []
    added = 0
    with atomic_directory(out_dir, DATASET_KIND, inputs=[data_dir, run_dir]) as staging:
        rounds_dir = staging / ".rounds"
        extra = {"source": "aggregation", "aggregation": {"data": str(data_dir), "run": str(run_dir), "plan": dataclasses.asdict(plan)}}
        with EpisodeWriter(staging, tuple(manifest["object_names"]), description=DESCRIPTION, manifest_extra=extra) as writer:
            for episode in episodes:
                writer.write(episode)
            current_run, train_s = run_dir, 0.0
            for round_index in range(1, plan.rounds + 1):
                if round_index > 1:
                    started = time.perf_counter()
                    current_run = rounds_dir / f"run-{round_index}"
                    train(episodes, config, current_run, dataset_name=f"round {round_index - 1} of {out_dir}", progress=False)
                    train_s = time.perf_counter() - started
                specs = plan.specs(round_index)
                started = time.perf_counter()
                rollouts = []
                bar = tqdm(total=len(specs), desc=f"round {round_index}/{plan.rounds}", unit="rollout", disable=not progress)
                for rollout in _rollouts(current_run, kind, control_rate_hz, specs, workers):
                    writer.write(rollout.episode)
                    episodes.append(rollout.episode)
                    rollouts.append(rollout)
                    bar.update()
                bar.close()
                added += len(rollouts)
                reports.append(_report(round_index, rollouts, time.perf_counter() - started, train_s))
        shutil.rmtree(rounds_dir, ignore_errors=True)
        final_manifest = json.loads((staging / MANIFEST_NAME).read_text(encoding="utf-8"))
        final_manifest["aggregation"]["rounds"] = [dataclasses.asdict(r) for r in reports]
        write_json_atomic(staging / MANIFEST_NAME, final_manifest)
    return {"episodes": len(episodes), "aggregated": added, "rounds": [dataclasses.asdict(r) for r in reports]}
