# Exercised by tests/test_data_merge.py
"""`lilac data merge`: one dataset from the episodes of several, e.g. imported real demonstrations
plus corrections generated in the simulated twin of their workspace.

Every source must be a complete dataset tracking the same objects in the same order, recorded at
one control rate (a model's actions are displacements per control step, so rates cannot mix).
Episodes are copied in source order, each source's in its write order, keeping only the episode
kinds asked for (`metadata.kind`: `task`, `correction`, `in-between`). Nothing is written until
every source has been read and checked; the output folder appears whole or not at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from lilac_robot.data.dataset import DATASET_KIND, EpisodeWriter, is_complete, read_episodes, read_manifest
from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.intents import intent_kind

EPISODE_KINDS: Final[tuple[str, ...]] = ("task", "correction", "in-between")


def episode_kind(episode: Episode) -> str:
    """An episode's kind: `metadata.kind`, else what its intent is (a task id: `task`)."""
    recorded = episode.metadata.get("kind")
    if recorded:
        return str(recorded)
    kind = intent_kind(episode.intent)
    return "task" if kind == "instruction" else kind


def merge_datasets(sources: Sequence[tuple[Path, frozenset[str]]], out_dir: Path) -> dict[str, Any]:
    """Write the new dataset `out_dir` from (source folder, kinds to keep) pairs; returns
    {"episodes": n, "sources": [{"path", "kinds", "episodes"}, ...]}."""
    if not sources:
        raise UserInputError("lilac data merge needs at least one source dataset")
    for _, kinds in sources:
        unknown = sorted(kinds - set(EPISODE_KINDS))
        if unknown or not kinds:
            raise UserInputError(f"unknown episode kind {unknown[0] if unknown else '(none)'!r}; choose from {', '.join(EPISODE_KINDS)}")
    paths = [Path(path) for path, _ in sources]
    check_output_folder(out_dir, DATASET_KIND, inputs=paths)
    object_names: tuple[str, ...] | None = None
    kept: list[tuple[Path, frozenset[str], list[Episode]]] = []
    rates: set[float] = set()
    for path, kinds in zip(paths, (k for _, k in sources), strict=True):
        manifest = read_manifest(path)
        if not is_complete(manifest):
            raise UserInputError(f"{path} is an unfinished dataset; finish it with lilac data generate --resume --out {path} first")
        names = tuple(manifest["object_names"])
        if object_names is not None and names != object_names:
            raise UserInputError(f"{path} tracks objects {list(names)}, the first source {list(object_names)}; merge datasets of one scene")
        object_names = names
        episodes = [episode for episode in read_episodes(path) if episode_kind(episode) in kinds]
        rates.update(float(episode.control_rate_hz) for episode in episodes)
        kept.append((path, kinds, episodes))
    if len(rates) > 1:
        raise UserInputError(f"the sources are recorded at {sorted(rates)} Hz; merge datasets of one control rate")
    assert object_names is not None
    report = [{"path": str(path), "kinds": sorted(kinds), "episodes": len(episodes)} for path, kinds, episodes in kept]
    total = sum(len(episodes) for _, _, episodes in kept)
    if total == 0:
        raise UserInputError("the sources hold no episode of the kinds asked for; check the --kinds of each source")
    with atomic_directory(out_dir, DATASET_KIND, inputs=paths) as staging:
        extra = {"source": "merge", "merged": report}
        with EpisodeWriter(staging, object_names, description="episodes merged from other datasets", manifest_extra=extra) as writer:
            for _, _, episodes in kept:
                for episode in episodes:
                    writer.write(episode)
    return {"episodes": total, "sources": report}
