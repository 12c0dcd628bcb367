# Exercised by tests/test_console_browser.py, tests/test_faults_kills.py
"""The training loop behind `lilac train`: one plain loop for every model kind.

Each batch of normalised steps (s, a) with utterance embedding l and alpha label goes through the
model's own `forward(s, l, alpha, targets)`, which returns the loss (`models.networks`: squared
reconstruction error; imitation adds the gripper's BCE). Imitation uses DART-style noise injection
(Laskey et al. 2017), offline: the commanded quantity of the state (TCP position for ee-delta,
joint positions for joint-delta) is perturbed by delta ~ N(0, sigma^2 I) and the label is steered
back towards the demonstration, a' = a - DART_RETURN_GAIN * delta, so the policy learns to recover
from its own drift. (True DART re-queries the expert while collecting; the scripted expert can do
that at generation time.)

Optimiser AdamW; learning rate schedule cosine (to 0 over the epochs) or step (x0.1 at 50 % and
75 %). The split is by episode, stratified by intent (an intent with fewer than three episodes
stays in training). The best validation epoch's weights are the run's weights. Seeded: torch, the
split, the shuffles and the utterance draws all derive from `seed`, so two runs on one machine give
bitwise-equal weights.

The run is built in a hidden staging folder and renamed into place only when it is finished
(`folders.atomic_directory`), so a killed process leaves no run at all. Ctrl-C after at least one
epoch finishes the run with the best weights so far (`metrics.json` status "interrupted") and still
ends with exit code 130; Ctrl-C before that leaves nothing. A loss that stops being finite ends
training with one sentence and no run (`UserInputError`, exit code 2).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from lilac_robot import __version__
from lilac_robot.data.episode import Episode
from lilac_robot.errors import UserInputError
from lilac_robot.folders import atomic_directory, check_output_folder
from lilac_robot.io import write_json_atomic
from lilac_robot.language.encoder import DEFAULT_ENCODER, shared_encoder
from lilac_robot.language.exemplars import DISTRACTORS, ExemplarIndex, choose_threshold
from lilac_robot.language.gates import LearnedGate
from lilac_robot.models.features import OFFSET_LOG_SCALE_M, PROPRIO_DIM, state_dim
from lilac_robot.models.networks import ImitationPolicy, LatentActionModel, ModelConfig, build_model
from lilac_robot.models.curves import TrainingCurves
from lilac_robot.models.normalization import Normalization
from lilac_robot.models.quality import HeldOut, StepTensors, imitation_quality, latent_quality, step_tensors
from lilac_robot.models.runs import METRICS_FILE, RUN_FILES, RUN_KIND, save_weights, write_run
from lilac_robot.models.samples import Samples, build_samples, kept_episodes, with_no_language_row
from lilac_robot.models.train_config import TrainConfig

log = logging.getLogger(__name__)

DART_RETURN_GAIN: Final[float] = 0.5


def split_episodes(episodes: Sequence[Episode], val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, validation) episode indices, stratified by intent (see the module docstring)."""
    rng = np.random.default_rng(seed)
    train, val = [], []
    for intent in sorted({e.intent for e in episodes}):
        members = [i for i, e in enumerate(episodes) if e.intent == intent]
        rng.shuffle(members)
        held = 0 if len(members) < 3 or val_fraction == 0 else max(1, round(val_fraction * len(members)))
        val.extend(members[:held])
        train.extend(members[held:])
    return sorted(train), sorted(val)


def displaced_object_features(features: torch.Tensor, delta: torch.Tensor, compressed: bool) -> torch.Tensor:
    """The (B, 3N) TCP-relative object features after the TCP moved by `delta` (B, 3), m: every
    offset d = p_obj - p_tcp becomes d - delta; `compressed` ("tcp-log") features
    c = sign(d) log(1 + |d| / s) are decompressed, displaced and compressed again."""
    shift = delta.repeat(1, features.shape[1] // 3)
    if not compressed:
        return features - shift
    offsets = torch.sign(features) * torch.expm1(features.abs()) * OFFSET_LOG_SCALE_M - shift
    return torch.sign(offsets) * torch.log1p(offsets.abs() / OFFSET_LOG_SCALE_M)


class Trainer:
    """Fits one model on `Samples`; `run()` returns the metrics written to metrics.json."""

    def __init__(
        self,
        config: TrainConfig,
        samples: Samples,
        train_steps: np.ndarray,
        val_steps: np.ndarray,
        language: np.ndarray,
        normalization: Normalization,
    ) -> None:
        self.config = config
        self.samples = samples
        self.normalization = normalization
        self.rng = np.random.default_rng(config.seed + 1)
        # One extra zero row for steps of episodes without utterances (no-language training).
        self.language = torch.as_tensor(with_no_language_row(language), dtype=torch.float32)
        self.alphas = torch.as_tensor(samples.row_alphas, dtype=torch.float32)
        self.train_steps, self.val_steps = train_steps, val_steps
        self.train = step_tensors(samples, normalization, train_steps)
        self.val = step_tensors(samples, normalization, val_steps) if len(val_steps) else None
        self.val_rows = self.samples.utterance_rows(val_steps, np.random.default_rng(config.seed + 2)) if len(val_steps) else None
        torch.manual_seed(config.seed)
        self.model_config = ModelConfig(
            config.model, samples.states.shape[1], samples.actions.shape[1], language.shape[1], config.hidden_dim
        )
        self.model = build_model(self.model_config)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
        self.scheduler = self._schedule()
        # DART: which state columns the action moves, and their raw -> normalised factors.
        moved = slice(7, 10) if config.action_space == "ee-delta" else slice(0, 7)
        self.dart_state_columns = moved
        self.dart_state_inv_std = torch.as_tensor(1.0 / normalization.state_std[moved], dtype=torch.float32)
        width = moved.stop - moved.start
        # With TCP-relative object features a TCP displacement moves every object offset by its negative.
        self.dart_offsets_follow = config.action_space == "ee-delta" and config.state_features != "absolute"
        self.dart_offsets_compressed = config.state_features == "tcp-log"
        self.dart_offset_mean = torch.as_tensor(normalization.state_mean[PROPRIO_DIM:], dtype=torch.float32)
        self.dart_offset_std = torch.as_tensor(normalization.state_std[PROPRIO_DIM:], dtype=torch.float32)
        self.dart_action_inv_scale = torch.as_tensor(1.0 / normalization.action_scale[:width], dtype=torch.float32)

    def _schedule(self) -> torch.optim.lr_scheduler.LRScheduler:
        epochs = self.config.epochs
        if self.config.schedule == "cosine":
            return torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda e: 0.5 * (1.0 + math.cos(math.pi * min(e, epochs) / epochs)))
        return torch.optim.lr_scheduler.MultiStepLR(self.optimizer, milestones=[epochs // 2, (3 * epochs) // 4], gamma=0.1)

    def loss(self, tensors: StepTensors, index: torch.Tensor | slice, rows: np.ndarray, noise: bool) -> torch.Tensor:
        """The model's loss on a batch (`noise`: apply the DART perturbations of the module docstring)."""
        states, actions = tensors.states[index], tensors.actions[index]
        row_tensor = torch.as_tensor(rows)
        language, alpha = self.language[row_tensor], self.alphas[row_tensor]
        if isinstance(self.model, LatentActionModel):
            _, loss = self.model(states, language, alpha, actions)
            return loss
        if noise and self.config.dart_sigma > 0:
            columns = self.dart_state_columns
            delta = torch.randn(states.shape[0], columns.stop - columns.start) * self.config.dart_sigma
            states = states.clone()
            states[:, columns] += delta * self.dart_state_inv_std
            if self.dart_offsets_follow:
                features = states[:, PROPRIO_DIM:] * self.dart_offset_std + self.dart_offset_mean
                moved = displaced_object_features(features, delta, self.dart_offsets_compressed)
                states[:, PROPRIO_DIM:] = (moved - self.dart_offset_mean) / self.dart_offset_std
            actions = actions.clone()
            actions[:, : delta.shape[1]] -= DART_RETURN_GAIN * delta * self.dart_action_inv_scale
        _, _, loss = self.model(states, language, alpha, actions, tensors.gripper[index])
        return loss

    def validation_loss(self) -> float:
        """Loss on the held-out episodes (no noise), or the training loss when nothing is held out."""
        self.model.eval()
        with torch.no_grad():
            if self.val is None:
                rows = self.samples.utterance_rows(self.train_steps, np.random.default_rng(self.config.seed + 3))
                value = float(self.loss(self.train, slice(None), rows, noise=False))
            else:
                assert self.val_rows is not None  # drawn whenever there are validation steps
                value = float(self.loss(self.val, slice(None), self.val_rows, noise=False))
        self.model.train()
        return value

    def held_out(self) -> HeldOut:
        """The validation tensors (or the training ones when nothing is held out) for `quality`."""
        if self.val is not None and self.val_rows is not None:
            tensors, rows = self.val, self.val_rows
        else:
            tensors, rows = self.train, self.samples.utterance_rows(self.train_steps, np.random.default_rng(self.config.seed + 3))
        row_tensor = torch.as_tensor(rows)
        return HeldOut(
            tensors.states,
            self.language[row_tensor],
            self.alphas[row_tensor],
            tensors.actions,
            rows,
            self.normalization.action_scale,
            tensors.gripper,
        )

    def run(self, run_dir: Path, progress: bool = True, curves: TrainingCurves | None = None) -> dict[str, Any]:
        """Train for the configured epochs, write the best weights and metrics.json into `run_dir`,
        return the metrics. Ctrl-C stops after the current batch (status "interrupted"); a
        non-finite loss raises `UserInputError`. `curves` (optional) receives each epoch's losses
        and learning rate and the final held-out quality; it only reads what the loop computed,
        so the weights do not depend on it."""
        from tqdm import tqdm

        best_loss, best_epoch, best_state = math.inf, -1, None
        history: list[dict[str, float]] = []
        started = time.perf_counter()
        status = "complete"
        bar = tqdm(range(self.config.epochs), desc=f"train {self.config.model}", unit="epoch", disable=not progress, leave=False)
        count = len(self.train_steps)
        initial_val_loss = self._finite(self.validation_loss(), "the initial validation loss", 0)
        self.model.train()
        try:
            for epoch in bar:
                order = self.rng.permutation(count)
                rows = self.samples.utterance_rows(self.train_steps[order], self.rng)
                epoch_loss = 0.0
                for start in range(0, count, self.config.batch_size):
                    batch = order[start : start + self.config.batch_size]
                    loss = self.loss(self.train, torch.as_tensor(batch), rows[start : start + self.config.batch_size], noise=True)
                    self.optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    self.optimizer.step()
                    epoch_loss += self._finite(loss.item(), "the training loss", epoch) * len(batch)
                learning_rate = float(self.optimizer.param_groups[0]["lr"])
                self.scheduler.step()
                val_loss = self._finite(self.validation_loss(), "the validation loss", epoch)
                history.append({"epoch": epoch, "train_loss": epoch_loss / count, "val_loss": val_loss})
                if curves is not None:
                    curves.epoch(epoch, epoch_loss / count, val_loss, learning_rate)
                if val_loss < best_loss:
                    best_loss, best_epoch = val_loss, epoch
                    best_state = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
                bar.set_postfix(loss=f"{epoch_loss / count:.4f}", val=f"{val_loss:.4f}", best=f"{best_loss:.4f}")
        except KeyboardInterrupt:
            status = "interrupted"
        finally:
            bar.close()
        metrics: dict[str, Any] = {
            "status": status,
            "train_seconds": time.perf_counter() - started,
            "epochs_run": len(history),
            "best_epoch": best_epoch,
            "best_val_loss": best_loss if best_state is not None else None,
            "initial_val_loss": initial_val_loss,
            "history": history,
            "train_steps": int(count),
            "val_steps": int(len(self.val_steps)),
            "validation": "held-out episodes" if self.val is not None else "training episodes (nothing held out)",
        }
        if best_state is not None:
            save_weights(run_dir, self.model, best_state)
            self.model.load_state_dict(best_state)
        self.model.eval()
        if best_state is not None:
            metrics["held_out"] = self.quality()
            if curves is not None:
                curves.held_out(metrics["held_out"], max(0, len(history) - 1))
        write_json_atomic(Path(run_dir) / METRICS_FILE, metrics)
        return metrics

    def _finite(self, value: float, what: str, epoch: int) -> float:
        """`value` if it is finite; otherwise training has diverged: one sentence, no run."""
        if not math.isfinite(value):
            raise UserInputError(
                f"training diverged: {what} became {value} in epoch {epoch + 1}; lower --learning-rate "
                f"(it is {self.config.learning_rate:g}) or check the data; no run was written"
            )
        return value

    def quality(self) -> dict[str, float]:
        """Held-out quality of the current (best) weights."""
        held_out = self.held_out()
        if isinstance(self.model, ImitationPolicy):
            return imitation_quality(self.model, held_out)
        return latent_quality(self.model, held_out, seed=self.config.seed)


def train(
    episodes: Sequence[Episode],
    config: TrainConfig,
    out_dir: Path,
    *,
    dataset_name: str = "",
    progress: bool = True,
    replace: bool = False,
    inputs: Iterable[Path] = (),
    tensorboard: bool = True,
) -> dict[str, Any]:
    """Train `config.model` on `episodes` and write a run directory at `out_dir`; return its metrics.

    Validates the settings and the output folder (not overlapping `inputs`, the dataset folders;
    `replace` only replaces a run lilac-robot wrote) before any work. The run appears at `out_dir`
    only when it is finished (module docstring); Ctrl-C re-raises KeyboardInterrupt afterwards.
    With `tensorboard` the run folder also gets TensorBoard event files (`models.curves`).
    """
    config.validate()
    check_output_folder(Path(out_dir), RUN_KIND, replace=replace, inputs=inputs, legacy_files=RUN_FILES)
    if not episodes:
        raise UserInputError(f"{dataset_name or 'the dataset'} has no episodes; generate or import demonstrations first")
    object_names = tuple(episodes[0].object_names)
    if any(tuple(e.object_names) != object_names for e in episodes):
        raise UserInputError(f"the episodes of {dataset_name or 'the dataset'} track different objects; train on one dataset at a time")
    rates = {float(e.control_rate_hz) for e in episodes}
    if len(rates) != 1:
        raise UserInputError(
            f"the episodes of {dataset_name or 'the dataset'} have control rates {sorted(rates)} Hz; train on episodes of one rate"
        )
    samples = build_samples(
        episodes,
        config.action_space,
        object_names,
        need_language=config.model != "nolang",
        where=dataset_name or "the dataset",
        state_features=config.state_features,
        utterance_pairing=config.utterance_pairing,
    )
    train_episodes, val_episodes = split_episodes(
        [episodes[i] for i in kept_episodes(episodes, need_language=config.model != "nolang")], config.val_fraction, config.seed
    )
    train_steps = np.flatnonzero(np.isin(samples.episode_of_step, train_episodes))
    val_steps = np.flatnonzero(np.isin(samples.episode_of_step, val_episodes))

    encoder = shared_encoder(None if config.encoder == DEFAULT_ENCODER else config.encoder)
    language = encoder.encode(list(samples.utterances)) if samples.utterances else np.zeros((0, encoder.dim), dtype=np.float32)
    if samples.utterances:
        threshold, selection = choose_threshold(language, samples.intents, encoder.encode(list(DISTRACTORS)))
        gate = LearnedGate.fit(language, samples.alphas)
    else:
        threshold, selection = 1.0, {"method": "no utterances (no-language run)"}
        gate = LearnedGate(np.zeros((encoder.dim, 3), dtype=np.float32), np.array([0.0, 0.0, 1.0], dtype=np.float32))
    index = ExemplarIndex(samples.utterances, samples.intents, language, threshold, selection)
    normalization = Normalization.fit(samples.states[train_steps], samples.actions[train_steps])
    control_rate_hz = rates.pop()
    normalization.check(f"the {config.action_space} actions of {dataset_name or 'the dataset'}", control_rate_hz)

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    try:
        trainer = Trainer(config, samples, train_steps, val_steps, language, normalization)
        run_config = {
            "model": trainer.model_config.to_json(),
            "train": asdict(config),
            "action_space": config.action_space,
            "object_names": list(object_names),
            "state_dim": state_dim(len(object_names)),
            "state_features": config.state_features,
            "control_rate_hz": control_rate_hz,
            "encoder": config.encoder,
            "gate": config.gate,
            "dataset": dataset_name,
            "lilac_robot_version": __version__,
        }
        with atomic_directory(Path(out_dir), RUN_KIND, replace=replace, inputs=inputs, legacy_files=RUN_FILES) as staging:
            write_run(staging, run_config, trainer.model, normalization, index, gate)
            write_json_atomic(staging / METRICS_FILE, {"status": "training"})
            curves = TrainingCurves(staging) if tensorboard else None
            try:
                metrics = trainer.run(staging, progress=progress, curves=curves)
            finally:
                if curves is not None:
                    curves.close()  # the event file is complete before the run folder is renamed into place
            if metrics["best_epoch"] < 0:
                raise KeyboardInterrupt  # stopped before one epoch finished: nothing worth keeping
        if metrics["status"] == "interrupted":
            raise KeyboardInterrupt
        return metrics
    finally:
        torch.set_num_threads(previous_threads)
