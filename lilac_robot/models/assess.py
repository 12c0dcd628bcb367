# Exercised by tests/test_train.py
"""Held-out quality of a saved run on any dataset (`lilac eval latent`).

Every step of the dataset is paired with one of its episode's utterances (seeded draw); the model
is conditioned, as at run time, on the embedding of that utterance's nearest exemplar in the run's
index, and on the utterance's alpha *label* from the dataset (so the figures measure the model,
not the gate). The figures are those of `lilac_robot.models.quality`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.language.encoder import DEFAULT_ENCODER, shared_encoder
from lilac_robot.models.networks import ImitationPolicy
from lilac_robot.models.quality import HeldOut, imitation_quality, latent_quality, step_tensors
from lilac_robot.models.runs import Run
from lilac_robot.models.samples import build_samples, with_no_language_row


def assess_run(run: Run, episodes: Sequence[Episode], where: str, seed: int = 0) -> dict[str, Any]:
    """Quality figures of `run` on `episodes` (all of them are treated as held out)."""
    object_names = tuple(run.config["object_names"])
    missing = sorted({n for n in object_names for e in episodes if n not in e.object_names})
    if missing:
        raise UserInputError(f"{where} does not track {missing[0]!r}, which the run's state needs; evaluate on a dataset of the same scene")
    samples = build_samples(
        episodes,
        str(run.config["action_space"]),
        object_names,
        need_language=run.kind != "nolang",
        where=where,
        state_features=run.state_features,
    )
    embedding_rows = np.zeros(len(samples.utterances) + 1, dtype=int)
    if samples.utterances:
        name = run.encoder_name
        encoder = shared_encoder(None if name == DEFAULT_ENCODER else name)
        embeddings = encoder.encode(list(samples.utterances))
        embedding_rows[:-1] = np.argmax(embeddings @ run.index.embeddings.T, axis=1) if run.index.size else 0
    language_table = with_no_language_row(run.index.embeddings.astype(np.float32))
    if not run.index.size:
        embedding_rows[:] = len(language_table) - 1
    steps = np.arange(samples.num_steps)
    rows = samples.utterance_rows(steps, np.random.default_rng(seed))
    tensors = step_tensors(samples, run.normalization, steps)
    held_out = HeldOut(
        states=tensors.states,
        language=torch.as_tensor(language_table[embedding_rows[rows]], dtype=torch.float32),
        alpha=torch.as_tensor(samples.row_alphas[rows], dtype=torch.float32),
        actions=tensors.actions,
        utterance_rows=rows,
        action_scale=run.normalization.action_scale,
        gripper=tensors.gripper,
    )
    if isinstance(run.model, ImitationPolicy):
        figures = imitation_quality(run.model, held_out)
    else:
        figures = latent_quality(run.model, held_out, seed=seed)
    return {"run": str(run.directory), "kind": run.kind, "data": where, "episodes": len(episodes), **figures}
