# Exercised by tests/test_data_merge.py
"""`lilac data merge`: one dataset from the episodes of several, e.g. imported real demonstrations
plus corrections generated in the simulated twin of their workspace.

Every source must be a complete dataset tracking the same objects in the same order, recorded at
one control rate (a model's actions are displacements per control step, so rates cannot mix).
Episodes are copied in source order, each source's in its write order, keeping only the episode
kinds asked for (`metadata.kind`, `choices.EPISODE_KINDS`). The output folder is staged
and appears whole or not at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lilac_robot.choices import EPISODE_KINDS
from lilac_robot.data.dataset import DATASET_KIND, EpisodeWriter, is_complete, iter_episodes, read_manifest
from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.intents import episode_kind_of


def episode_kind(episode: Episode) -> str:
    """An episode's kind: `metadata.kind`, else that of a demonstration of its intent."""
    recorded = episode.metadata.get("kind")
    return str(recorded) if recorded else episode_kind_of(episode.intent)


def merge_datasets(sources: Sequence[tuple[Path, frozenset[str]]], out_dir: Path) -> dict[str, Any]:
    """Write the new dataset `out_dir` from (source folder, kinds to keep) pairs; returns
    {"episodes": n, "sources": [{"path", "kinds", "episodes"}, ...]}. Episodes stream from source
    to output one at a time; a source that turns out not to fit aborts the staged folder."""
    if not sources:
        raise UserInputError("lilac data merge needs at least one source dataset")
    for _, kinds in sources:
        unknown = sorted(kinds - set(EPISODE_KINDS))
        if unknown or not kinds:
            raise UserInputError(f"unknown episode kind {unknown[0] if unknown else '(none)'!r}; choose from {', '.join(EPISODE_KINDS)}")
    paths = [Path(path) for path, _ in sources]
    check_output_folder(out_dir, DATASET_KIND, inputs=paths)
    object_names: tuple[str, ...] | None = None
    for path in paths:
        manifest = read_manifest(path)
        if not is_complete(manifest):
            raise UserInputError(f"{path} is an unfinished dataset; finish it with lilac data generate --resume --out {path} first")
        names = tuple(manifest["object_names"])
        if object_names is not None and names != object_names:
            raise UserInputError(f"{path} tracks objects {list(names)}, the first source {list(object_names)}; merge datasets of one scene")
        object_names = names
    assert object_names is not None
    report: list[dict[str, Any]] = []
    rates: set[float] = set()
    with atomic_directory(out_dir, DATASET_KIND, inputs=paths) as staging:
        with EpisodeWriter(staging, object_names, description="episodes merged from other datasets") as writer:
            for path, (_, kinds) in zip(paths, sources, strict=True):
                kept = 0
                for episode in iter_episodes(path):
                    if episode_kind(episode) not in kinds:
                        continue
                    rates.add(float(episode.control_rate_hz))
                    if len(rates) > 1:
                        raise UserInputError(f"the sources are recorded at {sorted(rates)} Hz; merge datasets of one control rate")
                    writer.write(episode)
                    kept += 1
                report.append({"path": str(path), "kinds": sorted(kinds), "episodes": kept})
            if writer.episodes_written == 0:
                raise UserInputError("the sources hold no episode of the kinds asked for; check the :KINDS of each source")
            writer.update_manifest(source="merge", merged=report)
    return {"episodes": sum(row["episodes"] for row in report), "sources": report}
