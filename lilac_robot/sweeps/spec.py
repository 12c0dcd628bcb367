# Exercised by tests/test_sweep.py, tests/test_ray_executor.py
"""The SPEC of `lilac sweep`: a TOML file naming a grid of generate -> [aggregate] -> train -> evaluate cells.

    [sweep]
    tasks = ["pick-banana", "pour-cereal"]   # or "all" (default)
    episodes = 10                            # evaluation episodes per cell and task (default 10)
    eval_seed = 0                            # first evaluation scene seed, the same for every cell (paired)

    [grid]                                   # every axis is a list; the grid is their product
    demos_per_task = [5, 10, 20]             # expert demonstrations per task (default [10])
    aggregation_rounds = [0]                 # rounds of `lilac data aggregate` (default [0]; see below)
    seeds = [0, 1]                           # data-generation and training seed (default [0])
    methods = ["lilac", "lila", "endeff"]    # default ["lilac"]
    conditions = ["nominal", "shifted"]      # default ["nominal"]
    users = ["oracle"]                       # default ["oracle"]

    [generate]                               # optional: GenerationPlan fields (corrections_per_intent,
    utterances_per_episode = 4               #   utterances_per_episode, perturb, max_attempts)

    [train]                                  # optional: TrainConfig fields (epochs, hidden_dim,
    epochs = 40                              #   batch_size, learning_rate, action_space, ...)

    [aggregate]                              # optional: AggregationPlan fields for aggregation_rounds > 0
    rollouts_per_task = 10                   #   (rollouts_per_task, users, condition)

A cell is one grid point. Its *effective* parameters drop what its method does not use (the
end-effector baseline needs no data or training), so grid points that would run the same thing
share one cell.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final

from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS, USER_GROUP_NAMES
from lilac_robot.methods import METHODS, MODEL_METHODS
from lilac_robot.intents import TASK_IDS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

AXES: Final[tuple[str, ...]] = ("demos_per_task", "aggregation_rounds", "seeds", "methods", "conditions", "users")
AXIS_DEFAULTS: Final[dict[str, list]] = {
    "demos_per_task": [10],
    "aggregation_rounds": [0],
    "seeds": [0],
    "methods": ["lilac"],
    "conditions": ["nominal"],
    "users": ["oracle"],
}
GENERATE_KEYS: Final[tuple[str, ...]] = ("corrections_per_intent", "utterances_per_episode", "perturb", "max_attempts")
AGGREGATE_KEYS: Final[tuple[str, ...]] = ("rollouts_per_task", "users", "condition")


@dataclass(frozen=True)
class Cell:
    """One cell's effective parameters (None where its method does not use the axis)."""

    method: str
    condition: str
    users: str
    demos_per_task: int | None
    aggregation_rounds: int | None
    seed: int | None

    @property
    def key(self) -> str:
        """A folder name that is the same for every grid point running this cell."""
        parts = [self.method, self.condition, self.users]
        if self.method in MODEL_METHODS:
            parts += [f"demos{self.demos_per_task}", f"rounds{self.aggregation_rounds}", f"seed{self.seed}"]
        return "_".join(parts)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated SPEC (module docstring)."""

    tasks: tuple[str, ...]
    episodes: int
    eval_seed: int
    axes: dict[str, list]
    generate: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    aggregate: dict[str, Any] = field(default_factory=dict)

    def swept_axes(self) -> list[str]:
        """The axes with more than one value (each gets a plot)."""
        return [axis for axis in AXES if len(self.axes[axis]) > 1]

    def grid(self) -> list[dict[str, Any]]:
        """Every grid point: one value per axis (singular names: demos_per_task, ..., seed, method, condition, user)."""
        points: list[dict[str, Any]] = [{}]
        for axis in AXES:
            points = [point | {axis: value} for point in points for value in self.axes[axis]]
        return points

    @staticmethod
    def cell_of(point: Mapping[str, Any]) -> Cell:
        """The effective cell a grid point runs."""
        uses_data = point["methods"] in MODEL_METHODS
        return Cell(
            point["methods"],
            point["conditions"],
            point["users"],
            point["demos_per_task"] if uses_data else None,
            point["aggregation_rounds"] if uses_data else None,
            point["seeds"] if uses_data else None,
        )


def _table(document: Mapping[str, Any], name: str, allowed: tuple[str, ...], where: Path) -> dict[str, Any]:
    table = document.get(name, {})
    if not isinstance(table, dict):
        raise UserInputError(f"{where}: [{name}] must be a table")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise UserInputError(f"{where}: [{name}] has the unknown key {unknown[0]!r}; allowed: {', '.join(allowed)}")
    return dict(table)


def _axis(values: Any, axis: str, where: Path) -> list:
    if not isinstance(values, list) or not values:
        raise UserInputError(f"{where}: [grid] {axis} must be a non-empty list, e.g. {axis} = {AXIS_DEFAULTS[axis]}")
    if len(set(map(str, values))) != len(values):
        raise UserInputError(f"{where}: [grid] {axis} lists a value twice")
    if axis in ("demos_per_task", "aggregation_rounds", "seeds"):
        least = 1 if axis == "demos_per_task" else 0
        bad = [v for v in values if not isinstance(v, int) or isinstance(v, bool) or v < least]
        if bad:
            raise UserInputError(f"{where}: [grid] {axis} holds {bad[0]!r}; it takes whole numbers of at least {least}")
    else:
        allowed = {"methods": METHODS, "conditions": EVALUATION_CONDITIONS, "users": USER_GROUP_NAMES}[axis]
        bad = [v for v in values if v not in allowed]
        if bad:
            raise UserInputError(f"{where}: [grid] {axis} holds {bad[0]!r}; choose from {', '.join(allowed)}")
    return list(values)


def parse_spec(text: str, where: Path) -> SweepSpec:
    """Validate SPEC text (the module docstring's format); one `UserInputError` sentence per problem."""
    from lilac_robot.aggregation.rounds import AggregationPlan
    from lilac_robot.data.generation_plan import GenerationPlan
    from lilac_robot.models.training import TrainConfig

    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise UserInputError(f"{where} is not valid TOML ({error}); see docs/cli.md for the sweep SPEC format") from None
    unknown = sorted(set(document) - {"sweep", "grid", "generate", "train", "aggregate"})
    if unknown:
        raise UserInputError(
            f"{where} has the unknown table [{unknown[0]}]; a SPEC has [sweep], [grid], [generate], [train] and [aggregate]"
        )
    sweep = _table(document, "sweep", ("tasks", "episodes", "eval_seed"), where)
    tasks = sweep.get("tasks", "all")
    if tasks == "all":
        tasks = list(TASK_IDS)
    if not isinstance(tasks, list) or not tasks or any(t not in TASK_IDS for t in tasks):
        raise UserInputError(f'{where}: [sweep] tasks must be "all" or a list of task ids from {", ".join(TASK_IDS)}')
    episodes, eval_seed = sweep.get("episodes", 10), sweep.get("eval_seed", 0)
    if not isinstance(episodes, int) or episodes < 1 or not isinstance(eval_seed, int) or eval_seed < 0:
        raise UserInputError(f"{where}: [sweep] episodes must be a whole number of at least 1 and eval_seed one of at least 0")
    grid = _table(document, "grid", AXES, where)
    axes = {axis: _axis(grid.get(axis, AXIS_DEFAULTS[axis]), axis, where) for axis in AXES}
    generate = _table(document, "generate", GENERATE_KEYS, where)
    train_keys = tuple(f.name for f in fields(TrainConfig) if f.name not in ("model", "seed"))
    train = _table(document, "train", train_keys, where)
    aggregate = _table(document, "aggregate", AGGREGATE_KEYS, where)
    if "users" in aggregate:
        if not isinstance(aggregate["users"], list):
            raise UserInputError(f'{where}: [aggregate] users must be a list of user groups, e.g. ["oracle", "population"]')
        aggregate["users"] = tuple(aggregate["users"])
    counts = {"corrections_per_intent": 0, "utterances_per_episode": 1, "max_attempts": 1}
    for key, least in counts.items():
        if key in generate and (not isinstance(generate[key], int) or generate[key] < least):
            raise UserInputError(f"{where}: [generate] {key} must be a whole number of at least {least}")
    if "perturb" in generate and not (isinstance(generate["perturb"], (int, float)) and 0.0 <= generate["perturb"] < 1.0):
        raise UserInputError(f"{where}: [generate] perturb is a fraction of steps in [0, 1)")
    try:
        GenerationPlan(tasks=tuple(tasks), **generate)
        TrainConfig(**train).validate()
        AggregationPlan(tasks=tuple(tasks), **aggregate).validate()
    except TypeError as error:
        raise UserInputError(f"{where}: a [generate], [train] or [aggregate] value has the wrong type ({error})") from None
    return SweepSpec(tuple(tasks), episodes, eval_seed, axes, generate, train, aggregate)


def load_spec(path: Path) -> tuple[SweepSpec, str]:
    """(the validated SPEC, its text) from a SPEC file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        raise UserInputError(f"{path} cannot be read as a UTF-8 text file; give the sweep's SPEC.toml") from None
    return parse_spec(text, path), text
