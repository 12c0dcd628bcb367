# Exercised by tests/test_faults_files.py, tests/test_faults_kills.py
"""Run directories: everything a trained model needs at run time, and nothing pickled.

    RUN/
      config.json                 schema version, model kind and shapes, action space, object order,
                                  control rate, encoder name, default gate, training settings
      weights.safetensors         the model's parameters (best validation checkpoint)
      normalization.json          state mean/std and action scale (`models.normalization`)
      exemplars.json              exemplar utterances, intents, acceptance threshold
      exemplar_embeddings.npy     (N, L) float32 exemplar embeddings
      intent_classifier.safetensors  the intent classifier on those embeddings (older runs: fitted on load)
      gate.json                   the default gate and its settings
      gate_learned.safetensors    the learned gate (always present: the other gates fall back to it)
      metrics.json                training status, losses and held-out quality
      taught/                     phrases people taught the index, as versions (`language.teaching`)

`load_run` checks the schema version, that training finished (`metrics.json` status "complete",
or "interrupted" by Ctrl-C after at least one epoch), the kind the caller expects, every tensor's
shape and finiteness, the normalisation statistics (`Normalization.check`), the exemplar index
(finite embeddings, a threshold in (0, 1]) and the learned gate (finite), and says in one sentence
naming the file and field what does not fit.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from lilac_robot.errors import UserInputError
from lilac_robot.folders import require_committed
from lilac_robot.io import write_bytes_atomic, write_json_atomic
from lilac_robot.language.encoder import DEFAULT_ENCODER
from lilac_robot.language.exemplars import EMBEDDINGS_FILE, INDEX_FILE, ExemplarIndex
from lilac_robot.language.gates import GATE_CONFIG_FILE, LEARNED_WEIGHTS_FILE, LearnedGate
from lilac_robot.language.intent_classifier import CLASSIFIER_FILE
from lilac_robot.language.teaching import IndexVersions
from lilac_robot.models.features import LEGACY_STATE_FEATURES
from lilac_robot.models.networks import MODEL_KINDS, ImitationPolicy, LatentActionModel, ModelConfig, build_model
from lilac_robot.models.normalization import Normalization
from lilac_robot.versions import warn_if_newer

RUN_SCHEMA_VERSION: Final[int] = 1
RUN_FORMAT: Final[str] = "lilac-robot run"
CONFIG_FILE: Final[str] = "config.json"
WEIGHTS_FILE: Final[str] = "weights.safetensors"
NORMALIZATION_FILE: Final[str] = "normalization.json"
METRICS_FILE: Final[str] = "metrics.json"
RUN_KIND: Final[str] = "run"
# Every file `lilac train` writes (how a run from before output markers is recognised, `folders`).
RUN_FILES: Final[frozenset[str]] = frozenset(
    {
        CONFIG_FILE,
        WEIGHTS_FILE,
        NORMALIZATION_FILE,
        METRICS_FILE,
        INDEX_FILE,
        EMBEDDINGS_FILE,
        CLASSIFIER_FILE,
        GATE_CONFIG_FILE,
        LEARNED_WEIGHTS_FILE,
    }
)
LOADABLE_STATUSES: Final[tuple[str, ...]] = ("complete", "interrupted")
MAX_MODEL_DIM: Final[int] = 4096  # any dimension in a run's model section (bounds what loading allocates)


@dataclass(frozen=True)
class Run:
    """A loaded run: its config, model (eval mode), statistics, exemplar index and learned gate."""

    directory: Path
    config: dict[str, Any]
    model_config: ModelConfig
    model: LatentActionModel | ImitationPolicy
    normalization: Normalization
    index: ExemplarIndex
    learned_gate: LearnedGate
    index_version: int = 0
    """The index version `index` is (0: as trained; else with the taught phrases of that version)."""

    @property
    def kind(self) -> str:
        """lilac | lila | nolang | imitation."""
        return self.model_config.kind

    @property
    def state_features(self) -> str:
        """How the state was featurised (`features.STATE_FEATURES`); runs without the key are absolute."""
        return str(self.config.get("state_features", LEGACY_STATE_FEATURES))

    @property
    def encoder_name(self) -> str:
        """The sentence encoder the run was trained with (the bundled one for runs without the key)."""
        return str(self.config.get("encoder", DEFAULT_ENCODER))


def save_weights(directory: Path, model: torch.nn.Module, state: dict[str, torch.Tensor] | None = None) -> None:
    """Write `state` (default: the model's current parameters) to weights.safetensors atomically."""
    from safetensors.torch import save

    tensors = {k: v.detach().clone().contiguous() for k, v in (state if state is not None else model.state_dict()).items()}
    write_bytes_atomic(Path(directory) / WEIGHTS_FILE, save(tensors))


def write_run(
    directory: Path,
    config: dict[str, Any],
    model: torch.nn.Module,
    normalization: Normalization,
    index: ExemplarIndex,
    learned_gate: LearnedGate,
) -> None:
    """Write every file of a run into an existing `directory` (metrics.json is written separately)."""
    directory = Path(directory)
    write_json_atomic(directory / CONFIG_FILE, {"schema_version": RUN_SCHEMA_VERSION, "format": RUN_FORMAT, **config})
    write_json_atomic(directory / NORMALIZATION_FILE, normalization.to_json())
    write_json_atomic(directory / GATE_CONFIG_FILE, {"name": config.get("gate", "learned")})
    index.save(directory)
    learned_gate.save(directory)
    save_weights(directory, model)


def read_config(run_dir: Path) -> dict[str, Any]:
    """config.json of a run, with its format, schema version and model kind checked."""
    run_dir = Path(run_dir)
    require_committed(run_dir)
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise UserInputError(f"{run_dir} is not a run directory (no {CONFIG_FILE}); give the --out folder of lilac train")
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserInputError(f"{path} is not valid JSON ({error}); retrain the run") from None
    if not isinstance(config, dict) or config.get("format") != RUN_FORMAT:
        raise UserInputError(f"{path} is not a lilac-robot run config; give the --out folder of lilac train")
    if config.get("schema_version") != RUN_SCHEMA_VERSION:
        raise UserInputError(
            f"{run_dir} uses run schema version {config.get('schema_version')}, this lilac-robot reads version {RUN_SCHEMA_VERSION}; retrain the run"
        )
    warn_if_newer(config.get("lilac_robot_version"), path)  # before the kind check: a newer version may know more kinds
    kind = config.get("model", {}).get("kind") if isinstance(config.get("model"), dict) else None
    if kind not in MODEL_KINDS:
        raise UserInputError(f"{path} names the unknown model kind {kind!r} (lilac-robot has {', '.join(MODEL_KINDS)}); retrain the run")
    return config


def require_finished(run_dir: Path) -> dict[str, Any]:
    """metrics.json of a run whose training finished (module docstring); one sentence otherwise."""
    path = Path(run_dir) / METRICS_FILE
    try:
        metrics = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserInputError(f"{run_dir} has no {METRICS_FILE}, so its training never finished; retrain the run") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserInputError(f"{path} is not valid JSON ({error}); retrain the run") from None
    status = metrics.get("status") if isinstance(metrics, dict) else None
    if status not in LOADABLE_STATUSES or (status == "interrupted" and metrics.get("best_val_loss") is None):
        raise UserInputError(
            f"{run_dir} is not a finished run ({METRICS_FILE} says status {status!r}: its training was stopped "
            "before it finished an epoch or was killed); retrain the run"
        )
    return metrics


def _read_weights(run_dir: Path, model: torch.nn.Module, kind: str) -> dict[str, torch.Tensor]:
    """weights.safetensors, every parameter present, of the model's shape and finite."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = run_dir / WEIGHTS_FILE
    try:
        state = load_file(str(path))
    except (OSError, SafetensorError) as error:
        raise UserInputError(f"cannot read {path} ({error}); retrain the run") from None
    expected = model.state_dict()
    for name, tensor in expected.items():
        if name not in state:
            raise UserInputError(f"{path} lacks parameter {name!r} of a {kind} model; the run is from another model version, retrain it")
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise UserInputError(
                f"{path} has {name} of shape {tuple(state[name].shape)}, its config needs {tuple(tensor.shape)}; retrain the run"
            )
        if not state[name].dtype.is_floating_point or not bool(torch.isfinite(state[name]).all()):
            raise UserInputError(f"{path} has non-finite or non-float values in {name}; retrain the run")
    extra = sorted(set(state) - set(expected))
    if extra:
        raise UserInputError(f"{path} has parameter {extra[0]!r}, which a {kind} model does not; the run is from another model, retrain it")
    return state


def _read_language(run_dir: Path, language_dim: int) -> tuple[ExemplarIndex, LearnedGate]:
    """The exemplar index and learned gate, with finite values and a usable threshold."""
    from safetensors import SafetensorError

    index = ExemplarIndex.load(run_dir)
    if index.embeddings.ndim != 2 or index.embeddings.shape[1] != language_dim:
        raise UserInputError(
            f"{run_dir}'s exemplar embeddings have shape {index.embeddings.shape}, its model expects {language_dim} columns; retrain the run"
        )
    if not np.all(np.isfinite(index.embeddings)):
        raise UserInputError(f"{run_dir / EMBEDDINGS_FILE} holds non-finite embeddings; retrain the run")
    if not 0.0 < index.threshold <= 1.0:
        raise UserInputError(
            f"{run_dir / INDEX_FILE} has threshold {index.threshold}; a cosine-similarity threshold must be in (0, 1], retrain the run"
        )
    if index.classifier is not None and not (np.all(np.isfinite(index.classifier.weights)) and np.all(np.isfinite(index.classifier.bias))):
        raise UserInputError(f"{run_dir / CLASSIFIER_FILE} holds non-finite weights; retrain the run")
    try:
        gate = LearnedGate.load(run_dir)
    except SafetensorError as error:  # LearnedGate.load does not catch the reader's own error type
        raise UserInputError(f"the learned gate {run_dir / LEARNED_WEIGHTS_FILE} is damaged ({error}); retrain the run") from None
    for name in ("weights", "bias"):
        if not np.all(np.isfinite(getattr(gate, name))):
            raise UserInputError(f"{run_dir / LEARNED_WEIGHTS_FILE} holds non-finite values in {name}; retrain the run")
    if gate.weights.shape[0] != language_dim:
        raise UserInputError(
            f"{run_dir / LEARNED_WEIGHTS_FILE} has weights for {gate.weights.shape[0]}-D embeddings, the run uses {language_dim}; retrain the run"
        )
    return index, gate


def load_run(run_dir: Path, kinds: tuple[str, ...] = MODEL_KINDS) -> Run:
    """Load a finished run whose model kind is one of `kinds`, every file validated (module docstring)."""
    run_dir = Path(run_dir)
    config = read_config(run_dir)
    try:
        model_config = ModelConfig(**config["model"])
    except (KeyError, TypeError) as error:
        raise UserInputError(f"{run_dir}/{CONFIG_FILE} has no valid model section ({error}); retrain the run") from None
    dims = {name: value for name, value in asdict(model_config).items() if name != "kind"}
    bad = [name for name, value in dims.items() if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_MODEL_DIM]
    if bad:
        raise UserInputError(
            f"{run_dir}/{CONFIG_FILE} has model {bad[0]} {dims[bad[0]]!r}; it must be a whole number from 1 to {MAX_MODEL_DIM}, retrain the run"
        )
    if model_config.kind not in kinds:
        raise UserInputError(
            f"{run_dir} holds a {model_config.kind} model, but this needs one of: {', '.join(kinds)}; give a run trained with --model {kinds[0]}"
        )
    require_finished(run_dir)
    control_rate_hz = config.get("control_rate_hz")
    if isinstance(control_rate_hz, bool) or not isinstance(control_rate_hz, int | float) or not 0 < control_rate_hz < float("inf"):
        raise UserInputError(
            f"{run_dir}/{CONFIG_FILE} has control_rate_hz {control_rate_hz!r}; it must be a positive number of Hz, retrain the run"
        )
    try:
        model = build_model(model_config)
    except (TypeError, ValueError, RuntimeError) as error:
        raise UserInputError(f"{run_dir}/{CONFIG_FILE} describes a model that cannot be built ({error}); retrain the run") from None
    model.load_state_dict(_read_weights(run_dir, model, model_config.kind))
    model.eval()
    try:
        normalization_json = json.loads((run_dir / NORMALIZATION_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserInputError(f"cannot read {run_dir / NORMALIZATION_FILE} ({error}); retrain the run") from None
    if not isinstance(normalization_json, dict):
        raise UserInputError(f"{run_dir / NORMALIZATION_FILE} is not a JSON object; retrain the run")
    normalization = Normalization.from_json(normalization_json, model_config.state_dim, model_config.action_dim)
    normalization.check(str(run_dir / NORMALIZATION_FILE), float(control_rate_hz))
    index, gate = _read_language(run_dir, model_config.language_dim)
    versions = IndexVersions(run_dir)
    version = versions.current
    return Run(run_dir, config, model_config, model, normalization, versions.load(index, version), gate, version)
