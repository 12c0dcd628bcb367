# Exercised by tests/test_models_properties.py, tests/test_faults_files.py
"""The inference runtime that controllers call once per control step.

`LatentActionRuntime.load(run_dir)` (LILAC, LILA, no-language) offers
    parse(utterance) -> ParseResult          reading -> encoder -> exemplar index -> gate; never raises
    basis(observation, parse) -> (2, d)      in raw action units per control step, so the action
                                             for joystick z is basis.T @ z (z = 0 -> exactly 0)
    decode(observation, parse, z) -> (d,)    = basis(observation, parse).T @ z
and the attributes kind, action_space, control_rate_hz, object_names. A controller turns an
ee-delta action into a twist as action * control_rate_hz.

`ImitationRuntime.load(run_dir)` offers parse and act(observation, parse) -> (action (d,), gripper).

Fast path: the basis path runs in numpy (`NumpyLatentDecoder`) on the module's own layers, with
its FiLM terms gamma(l), beta(l) (`FusedContext.film_terms`, once per (exemplar, alpha)) and its
Gram-Schmidt (`networks.gram_schmidt` in numpy arithmetic); with alpha = 0 (or no language) the
whole basis is state-independent and is computed once per utterance and cached. The torch module
stays available (`run.model`) as the reference; the two agree to float32 precision (tested).
Raw-unit basis: B_raw[i, j] = B[i, j] * action_scale[j] (actions are normalised by scale only).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lilac_robot.errors import UserInputError
from lilac_robot.language.encoder import DEFAULT_ENCODER, SentenceEncoder, shared_encoder
from lilac_robot.language.exemplars import ExemplarIndex
from lilac_robot.language.gates import AlphaGate, TableGate, read_alpha_table
from lilac_robot.language.parser import ParseResult, UtteranceParser
from lilac_robot.language.prompt_gate import PromptBackend, PromptGate
from lilac_robot.language.teaching import IndexVersions, TeachingRefused, taught_phrases, with_taught_phrase
from lilac_robot.models.features import state_vector
from lilac_robot.models.networks import LATENT_KINDS, UNIT_EPS, ImitationPolicy, LatentActionModel, gram_schmidt
from lilac_robot.models.runs import Run, load_run
from lilac_robot.robot.base import Observation

log = logging.getLogger(__name__)


def gate_for_run(
    run: Run, name: str | None = None, *, table_path: Path | None = None, prompt_backend: PromptBackend | None = None
) -> AlphaGate:
    """The gate `name` (default: the run's) built on the run's learned gate (every fallback ends there)."""
    name = name or str(run.config.get("gate", "learned"))
    if name == "learned":
        return run.learned_gate
    if name == "table":
        if table_path is None:
            raise UserInputError("the table gate needs an alpha table; pass --table FILE.json (utterance -> 0, 0.5 or 1)")
        return TableGate(read_alpha_table(table_path), run.learned_gate)
    if name == "prompt":
        if prompt_backend is None:
            raise UserInputError("the prompt gate needs a language model; pass --prompt-url and --prompt-model, or --prompt-local FOLDER")
        return PromptGate(prompt_backend, run.learned_gate)
    raise UserInputError(f"unknown gate {name!r}; choose learned, prompt or table")


def _numpy(tensor: torch.Tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float32)


Layer = tuple[np.ndarray, np.ndarray]  # (weight (out, in), bias (out,)), float32


def _mlp_layers(sequential: torch.nn.Sequential) -> list[Layer]:
    """The (weight, bias) of each Linear of a `networks.mlp` stack: Linear, ReLU, ..., Linear.

    Raises ValueError for any other shape of stack, so a changed network cannot silently
    disagree with the numpy forward pass (`_forward`)."""
    modules = list(sequential)
    linear = [m for m in modules[0::2] if isinstance(m, torch.nn.Linear)]
    if len(modules) % 2 == 0 or len(linear) != len(modules[0::2]) or not all(isinstance(m, torch.nn.ReLU) for m in modules[1::2]):
        raise ValueError(f"the numpy decoder needs Linear, ReLU, ..., Linear; got {[type(m).__name__ for m in modules]}")
    return [(_numpy(m.weight), _numpy(m.bias)) for m in linear]


def _forward(features: np.ndarray, layers: Sequence[Layer]) -> np.ndarray:
    """y = W_k relu(... relu(W_1 x + b_1) ...) + b_k, single sample, float32 (ReLU between layers)."""
    hidden = features
    for i, (weight, bias) in enumerate(layers):
        hidden = weight @ hidden
        hidden += bias
        if i < len(layers) - 1:
            np.maximum(hidden, 0.0, out=hidden)
    return hidden


class NumpyLatentDecoder:
    """The latent-action network's basis path in numpy, single sample (see `models.networks`).

    Per utterance (`condition`) the FiLM and gate terms are folded into the basis head's first
    layer W1, b1. With u = unit(E(s)), h' = gamma * (alpha u + unit(h0)) + beta, so

        W1 h' + b1 = (W1 diag(gamma alpha)) u + (W1 (gamma * unit(h0) + beta) + b1) = W1' u + b1',

    and a step costs the state encoder, one matrix-vector product per layer and Gram-Schmidt. With
    alpha = 0 the basis itself is fixed per utterance (`UtteranceTerms.fixed_basis`).
    """

    def __init__(self, model: LatentActionModel) -> None:
        context = model.context
        self.kind = model.config.kind
        self.latent_dim, self.action_dim = model.config.latent_dim, model.config.action_dim
        self.encoder_layers = _mlp_layers(context.state_encoder)
        self.head_layers = _mlp_layers(model.basis_head)
        no_context = _numpy(context.no_context)
        self.no_context_unit = no_context / max(float(np.linalg.norm(no_context)), UNIT_EPS)
        self._context = context

    def film_terms(self, language: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gamma, beta) for one embedding (L,): the module's own `FusedContext.film_terms`."""
        with torch.no_grad():
            gamma, beta = self._context.film_terms(torch.as_tensor(language, dtype=torch.float32))
        return _numpy(gamma), _numpy(beta)

    def condition(self, language: np.ndarray, alpha: float) -> UtteranceTerms:
        """The per-utterance terms for an embedding (L,) and a gate value (LILA/no-language use 1)."""
        alpha = float(alpha) if self.kind == "lilac" else 1.0
        gamma, beta = self.film_terms(language)
        offset = gamma * self.no_context_unit + beta
        head_weight, head_bias = self.head_layers[0]
        if alpha == 0.0:
            return UtteranceTerms(alpha, None, None, self._head(offset, (head_weight, head_bias)))
        first_weight = np.ascontiguousarray(head_weight * (gamma * np.float32(alpha))[None, :])
        first_bias = (head_weight @ offset + head_bias).astype(np.float32)
        return UtteranceTerms(alpha, first_weight, first_bias, None)

    def _head(self, features: np.ndarray, first_layer: Layer) -> np.ndarray:
        """The basis head with its first layer replaced by `first_layer` (the folded one), then Gram-Schmidt."""
        raw = _forward(features, [first_layer, *self.head_layers[1:]])
        return orthonormal_rows(raw.reshape(self.latent_dim, self.action_dim))

    def bases(self, state_normalised: np.ndarray, conditioned: UtteranceTerms) -> np.ndarray:
        """Orthonormal (n, d) bases in normalised units for one normalised state (D,)."""
        if conditioned.fixed_basis is not None:
            return conditioned.fixed_basis
        assert conditioned.first_weight is not None and conditioned.first_bias is not None  # alpha > 0 folds them
        encoded = _forward(state_normalised, self.encoder_layers)
        encoded /= max(float(np.sqrt(encoded @ encoded)), UNIT_EPS)
        return self._head(encoded, (conditioned.first_weight, conditioned.first_bias))


def orthonormal_rows(raw: np.ndarray) -> np.ndarray:
    """Rows of one (n, d) float32 matrix orthonormalised: `networks.gram_schmidt` in numpy arithmetic."""
    return np.array(gram_schmidt(raw, np.dot, lambda v: v / max(math.sqrt(v.dot(v)), UNIT_EPS)))


@dataclass(frozen=True)
class UtteranceTerms:
    """Per-utterance terms of `NumpyLatentDecoder`: folded first layer, or the fixed basis (alpha = 0)."""

    alpha: float
    first_weight: np.ndarray | None
    first_bias: np.ndarray | None
    fixed_basis: np.ndarray | None


@dataclass(frozen=True)
class IndexChange:
    """A new exemplar index for a runtime (`_LanguageRuntime.use_index`): after teaching `phrase`
    as `intent` (standing for `stands_for`), or after an undo back to `version`."""

    action: str  # "teach" | "undo"
    version: int
    index: ExemplarIndex
    phrase: str | None = None
    intent: str | None = None
    stands_for: str | None = None

    def to_json(self) -> dict[str, Any]:
        """What a session log records of it (the index itself is the run's version `version`)."""
        return {"action": self.action, "version": self.version, "phrase": self.phrase, "intent": self.intent, "stands_for": self.stands_for}


class _LanguageRuntime:
    """Loading, parsing and state features shared by the latent and imitation runtimes."""

    kinds: tuple[str, ...] = ()

    def __init__(self, run: Run, gate: AlphaGate, encoder: SentenceEncoder) -> None:
        self.run = run
        self.kind: str = run.kind
        self.action_space: str = str(run.config["action_space"])
        self.control_rate_hz: float = float(run.config["control_rate_hz"])
        self.object_names: tuple[str, ...] = tuple(run.config["object_names"])
        self.state_features: str = run.state_features
        self.index = run.index
        self.index_version = run.index_version
        self.versions = IndexVersions(run.directory)
        self.parser = UtteranceParser(run.index, gate, encoder)
        self._state_mean = run.normalization.state_mean.astype(np.float32)
        self._state_inv_std = (1.0 / run.normalization.state_std).astype(np.float32)
        self.action_scale = run.normalization.action_scale.astype(np.float32)

    @classmethod
    def load(
        cls,
        run_dir: Path,
        gate: str | None = None,
        *,
        table_path: Path | None = None,
        prompt_backend: PromptBackend | None = None,
        encoder: SentenceEncoder | None = None,
    ):  # noqa: ANN206 -- returns cls
        """Load a run of one of `cls.kinds`; one sentence if it is another model or damaged."""
        run = load_run(Path(run_dir), cls.kinds)
        name = run.encoder_name
        encoder = encoder or shared_encoder(None if name == DEFAULT_ENCODER else name)
        if encoder.dim != run.model_config.language_dim:
            raise UserInputError(
                f"the sentence encoder {name} gives {encoder.dim}-D embeddings, the run needs {run.model_config.language_dim}; use the encoder the run was trained with"
            )
        encoder.remember(run.index.utterances, run.index.embeddings)  # a known exemplar needs no forward pass
        return cls(run, gate_for_run(run, gate, table_path=table_path, prompt_backend=prompt_backend), encoder)

    @property
    def gate(self) -> AlphaGate:
        """The gate in use."""
        return self.parser.gate

    def parse(self, utterance: str) -> ParseResult:
        """See `UtteranceParser.parse`; never raises."""
        return self.parser.parse(utterance)

    # -- teaching (language.teaching) ---------------------------------------------------------
    def teach(self, utterance: str, intent: str) -> IndexChange:
        """Teach `utterance` as `intent`: the grown index (classifier refitted), saved as a new
        version of the run and made current on disk. It is not in force until `use_index`, so a
        session applies it between two steps. `TeachingRefused` says why it cannot be taught."""
        phrase, embedding = self.parser.teaching(utterance, intent)
        index = with_taught_phrase(self.index, phrase, embedding, intent)
        version = self.versions.save(index, parent=self.index_version)
        return IndexChange("teach", version, index, phrase, intent, index.stands_for[phrase])

    def undo_teaching(self) -> IndexChange:
        """The index of the version before the one in force, made current on disk (not yet in force)."""
        if self.index_version == 0:
            raise TeachingRefused("nothing to undo: the index is as the run was trained")
        parent = self.versions.parent_of(self.index_version)
        index = self.saved_index(parent)
        self.versions.select(parent)
        return IndexChange("undo", parent, index)

    def saved_index(self, version: int) -> ExemplarIndex:
        """The run's index version `version` as saved (0: as trained), without changing what is current."""
        trained = self.run.index if self.run.index_version == 0 else ExemplarIndex.load(self.run.directory)
        return self.versions.load(trained, version)

    def use_index(self, change: IndexChange) -> None:
        """Put `change`'s index in force for every parse from now on."""
        phrases = taught_phrases(change.index)
        if phrases:
            self.parser.encoder.remember([p.phrase for p in phrases], change.index.embeddings[change.index.training_size :])
        self.index = change.index
        self.parser.index = change.index
        self.index_version = change.version

    def normalised_state(self, observation: Observation) -> np.ndarray:
        """(D,) float32 (s - mean) / std of an observation."""
        return (
            state_vector(observation, self.object_names, self.state_features).astype(np.float32) - self._state_mean
        ) * self._state_inv_std

    def language_of(self, parse: ParseResult | None) -> tuple[np.ndarray, float]:
        """(exemplar embedding (L,), alpha) of an accepted parse; ValueError otherwise."""
        if parse is None or not parse.accepted or parse.exemplar is None or parse.alpha is None:
            raise ValueError("a language-conditioned model needs an accepted ParseResult; parse an instruction first")
        return self.index.embeddings[self.index.row_of(parse.exemplar)], float(parse.alpha)


class LatentActionRuntime(_LanguageRuntime):
    """LILAC / LILA / no-language at run time (see the module docstring)."""

    kinds = LATENT_KINDS

    def __init__(self, run: Run, gate: AlphaGate, encoder: SentenceEncoder) -> None:
        super().__init__(run, gate, encoder)
        assert isinstance(run.model, LatentActionModel)
        self.model: LatentActionModel = run.model
        self.decoder = NumpyLatentDecoder(run.model)
        self._conditioning: dict[tuple[str | None, float], tuple[UtteranceTerms, np.ndarray | None]] = {}

    def conditioning(self, parse: ParseResult | None) -> tuple[UtteranceTerms, np.ndarray | None]:
        """(per-utterance decoder terms, raw-unit fixed basis or None), cached by (exemplar, alpha)."""
        if self.kind == "nolang":
            key: tuple[str | None, float] = (None, 1.0)
        else:
            if parse is None or not parse.accepted:
                raise ValueError("a language-conditioned model needs an accepted ParseResult; parse an instruction first")
            key = (parse.exemplar, float(parse.alpha))  # type: ignore[arg-type]
        cached = self._conditioning.get(key)
        if cached is None:
            if self.kind == "nolang":
                language, alpha = np.zeros(self.index.embeddings.shape[1], dtype=np.float32), 1.0
            else:
                language, alpha = self.language_of(parse)
            conditioned = self.decoder.condition(language, alpha)
            fixed = conditioned.fixed_basis * self.action_scale if conditioned.fixed_basis is not None else None
            cached = (conditioned, fixed)
            self._conditioning[key] = cached
        return cached

    def basis_normalised_state(self, state_normalised: np.ndarray, parse: ParseResult | None) -> np.ndarray:
        """(2, d) raw-unit basis from an already normalised state (D,) float32 (the decode fast path)."""
        conditioned, fixed = self.conditioning(parse)
        if fixed is not None:
            return fixed
        return self.decoder.bases(state_normalised, conditioned) * self.action_scale

    def basis(self, observation: Observation, parse: ParseResult | None) -> np.ndarray:
        """(2, d) basis in raw action units per control step: action = basis.T @ z."""
        conditioned, fixed = self.conditioning(parse)
        if fixed is not None:
            return fixed
        return self.decoder.bases(self.normalised_state(observation), conditioned) * self.action_scale

    def decode(self, observation: Observation, parse: ParseResult | None, z: np.ndarray) -> np.ndarray:
        """(d,) action for joystick z in [-1, 1]^2: basis.T @ z."""
        return np.asarray(z, dtype=np.float32) @ self.basis(observation, parse)


class ImitationRuntime(_LanguageRuntime):
    """Language- and correction-aware imitation at run time."""

    kinds = ("imitation",)

    def __init__(self, run: Run, gate: AlphaGate, encoder: SentenceEncoder) -> None:
        super().__init__(run, gate, encoder)
        assert isinstance(run.model, ImitationPolicy)
        self.model: ImitationPolicy = run.model

    def act(self, observation: Observation, parse: ParseResult) -> tuple[np.ndarray, float]:
        """(action (d,) raw units per control step, gripper 0 open / 1 closed) for this state."""
        language, alpha = self.language_of(parse)
        state = torch.as_tensor(self.normalised_state(observation))[None]
        with torch.no_grad():
            action, gripper_logit, _ = self.model(state, torch.as_tensor(language)[None], torch.tensor([alpha]))
        return action[0].numpy() * self.action_scale, float(gripper_logit[0] > 0)
