# Exercised by tests/test_cli_bench.py
"""`lilac bench models`: training time, decode latency (fast path vs the reference way), correction latency.

* train_seconds: `train()` of LILAC with the default settings (100 epochs; `--quick`: 20), everything
  `lilac train` does after reading the dataset: embedding, threshold, gate, training, quality.
  Data: the dataset at $LILAC_BENCH_DATA (the default generated dataset, `lilac data generate`),
  else synthetic episodes of the same shape (5 tasks x 10 + corrections); `train_data` says which.
* decode_p99_us: one decode step, normalised state and z -> action, single sample, through the
  runtime's numpy fast path (FiLM terms precomputed per utterance), for an instruction (alpha = 1,
  so the basis is recomputed every step). decode_eager_p99_us: the same model called the way the
  reference code does, a torch eager forward with a batch of one under no_grad. Same run, same state.
  decode_with_features_p99_us adds building the state vector from an Observation.
* correction_p95_ms: utterance string (never seen before, so not cached) -> new control space:
  screening, encoding, intent classification and exemplar retrieval, learned gate, basis.
  correction_cached_p95_ms: the same utterance said again. correction_encoder says whether single
  sentences went through the traced encoder forward or the eager modules (`language.encoder`).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch


def _percentile_us(samples_ns: list[int], q: float) -> float:
    return float(np.percentile(np.asarray(samples_ns) / 1e3, q))


def _episodes() -> tuple[list[Any], str]:
    path = os.environ.get("LILAC_BENCH_DATA")
    if path:
        from lilac_robot.data.dataset import read_episodes

        return read_episodes(Path(path)), f"dataset {path}"
    from lilac_robot.models.synthetic import synthetic_episodes

    return synthetic_episodes(
        seed=0, per_task=10, per_correction=3, steps=60
    ), "synthetic (models.synthetic: 5 tasks x 10 + 3 per correction, 60 steps); set LILAC_BENCH_DATA to a generated dataset"


def run(args: argparse.Namespace) -> dict[str, Any]:
    from lilac_robot.language.encoder import shared_encoder
    from lilac_robot.models.runtime import LatentActionRuntime
    from lilac_robot.models.training import TrainConfig, train
    from lilac_robot.robot.base import Observation
    from lilac_robot.users.vocabulary import load_vocabulary

    quick = bool(getattr(args, "quick", False))
    episodes, source = _episodes()
    shared_encoder()  # loading the encoder is start-up, not training
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "lilac"
        config = TrainConfig(model="lilac", epochs=20 if quick else TrainConfig.epochs)
        started = time.perf_counter()
        metrics = train(episodes, config, run_dir, dataset_name=source, progress=False)
        train_seconds = time.perf_counter() - started
        runtime = LatentActionRuntime.load(run_dir)

    episode = next(e for e in episodes if e.intent == "pick-banana")
    step = episode.num_steps // 2
    observation = Observation(
        0.0,
        episode.joint_positions[step],
        np.zeros(7),
        episode.ee_position[step],
        episode.ee_quat[step],
        float(episode.gripper_width[step]),
        {n: episode.object_positions[step, i] for i, n in enumerate(episode.object_names)},
    )
    instruction = runtime.parse(episode.utterances[0].text)
    state = runtime.normalised_state(observation)
    z = np.array([0.4, -0.6], dtype=np.float32)
    repeats = 2000 if quick else 20000

    def timed(function: Any) -> list[int]:
        for _ in range(200):
            function()
        samples = []
        for _ in range(repeats):
            begin = time.perf_counter_ns()
            function()
            samples.append(time.perf_counter_ns() - begin)
        return samples

    fast = timed(lambda: z @ runtime.basis_normalised_state(state, instruction))
    with_features = timed(lambda: runtime.decode(observation, instruction, z))
    model = runtime.model
    state_t = torch.as_tensor(state)[None]
    language_t = torch.as_tensor(runtime.index.embeddings[runtime.index.row_of(instruction.exemplar)])[None]
    alpha_t = torch.tensor([float(instruction.alpha)])
    z_t = torch.as_tensor(z)[None]

    def eager() -> torch.Tensor:
        with torch.no_grad():
            return model.decode(model.bases(state_t, language_t, alpha_t), z_t)[0] * torch.as_tensor(runtime.action_scale)

    eager_samples = timed(eager)
    agreement = float(np.max(np.abs(eager().numpy() - z @ runtime.basis_normalised_state(state, instruction))))

    vocabulary = load_vocabulary()
    phrasings = [p for intent in vocabulary.phrasings for p in vocabulary.phrasings[intent]]
    suffixes = ["", " please", " now", " a little", " again", " quickly", " slowly", " for me"]
    novel = [f"{p}{s}" for s in suffixes for p in phrasings][: 100 if quick else 400]
    correction_ms, cached_ms = [], []
    for text in novel:
        begin = time.perf_counter_ns()
        parse = runtime.parse(text)
        if parse.accepted:
            runtime.basis(observation, parse)
        correction_ms.append((time.perf_counter_ns() - begin) / 1e6)
    for text in novel[:100]:
        begin = time.perf_counter_ns()
        parse = runtime.parse(text)
        if parse.accepted:
            runtime.basis(observation, parse)
        cached_ms.append((time.perf_counter_ns() - begin) / 1e6)

    return {
        "train_seconds": round(train_seconds, 2),
        "train_data": source,
        "train_epochs": config.epochs,
        "train_steps": metrics["train_steps"],
        "held_out": metrics.get("held_out"),
        "decode_p50_us": round(_percentile_us(fast, 50), 2),
        "decode_p99_us": round(_percentile_us(fast, 99), 2),
        "decode_with_features_p99_us": round(_percentile_us(with_features, 99), 2),
        "decode_eager_p50_us": round(_percentile_us(eager_samples, 50), 2),
        "decode_eager_p99_us": round(_percentile_us(eager_samples, 99), 2),
        "decode_speedup_p99": round(_percentile_us(eager_samples, 99) / _percentile_us(fast, 99), 1),
        "decode_fast_vs_eager_max_abs_diff": agreement,
        "correction_p50_ms": round(float(np.percentile(correction_ms, 50)), 2),
        "correction_p95_ms": round(float(np.percentile(correction_ms, 95)), 2),
        "correction_cached_p95_ms": round(float(np.percentile(cached_ms, 95)), 3),
        "correction_utterances": len(novel),
        "correction_accepted_share": round(float(np.mean([runtime.parse(t).accepted for t in novel])), 3),
        "correction_encoder": "traced" if runtime.parser.encoder.traced else "eager",
        "gate": runtime.gate.name,
        "torch_threads": torch.get_num_threads(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "targets": {"train_seconds": 120, "decode_p99_us": 100, "correction_p95_ms": 30},
    }
