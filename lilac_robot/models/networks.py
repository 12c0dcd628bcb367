# Exercised by tests/test_models_properties.py
"""The PyTorch models and their losses: LILAC, LILA, no-language latent actions, and language-conditioned imitation.

Notation: s the normalised state (D), l the unit sentence embedding of the retrieved exemplar (L),
alpha in {0, 0.5, 1} the gate value, a the normalised action (d), n = 2 the latent dimension,
H the hidden width, unit(x) = x / max(||x||, 1e-12).

Fused context (`FusedContext`), shared by every model:
    h  = alpha * unit(E(s)) + unit(h0)            E: MLP D -> H -> H, h0 in R^H learned
    h' = gamma(l) * h + beta(l)                   FiLM: gamma = 1 + W_g l + b_g, beta = W_b l + b_b
  With alpha = 0, h = unit(h0) exactly (0 * x = 0 and 0 + y = y in IEEE arithmetic for finite x),
  so h' and everything after it depend on the language alone, bitwise.

Latent-action models (`LatentActionModel`, kind "lilac" | "lila" | "nolang"):
    V  = BasisHead(h')  in R^{n x d}              MLP H -> H -> n d
    B  = orthonormalize(V)                        Gram-Schmidt, rows of B orthonormal
    z  = tanh(Encoder([h', a]))  in [-1, 1]^n     MLP H + d -> H -> n   (training only)
    a_hat = B^T z = sum_i z_i B_i                 z = 0 gives exactly a_hat = 0
    loss  = mean_batch,j (a_hat_j - a_j)^2        the squared reconstruction error
  "lilac" uses the gate; "lila" fixes alpha = 1 (Karamcheti et al. 2021a); "nolang" fixes alpha =
  1 and has no FiLM (gamma = 1, beta = 0): the language-free latent actions of Losey et al.

Imitation (`ImitationPolicy`): the same fused context, then
    a_hat = ActionHead(h')  (d),  g = GripperHead(h')  (logit of "closed"),
    loss  = mean_batch,j (a_hat_j - a_j)^2 + BCE(g, closed)    closed in {0, 1} the commanded gripper.

`forward(s, l, alpha, ...targets)` returns the predictions and the loss, as one module so the
model and its loss read together; the training loop (`models.training`) only batches, perturbs
(DART) and steps the optimiser. The latent models always take the action (their encoder reads it),
so they always return a loss; imitation returns loss None without targets (run time).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any, Final, TypeVar

import numpy as np
import torch
from torch import nn

from lilac_robot.methods import LATENT_METHODS, MODEL_METHODS

LATENT_KINDS: Final[tuple[str, ...]] = LATENT_METHODS
MODEL_KINDS: Final[tuple[str, ...]] = MODEL_METHODS
UNIT_EPS: Final[float] = 1e-12


@dataclass(frozen=True)
class ModelConfig:
    """Shapes and kind of a model; stored in a run's config.json."""

    kind: str
    state_dim: int
    action_dim: int
    language_dim: int = 384
    hidden_dim: int = 128
    latent_dim: int = 2

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)


def unit(x: torch.Tensor) -> torch.Tensor:
    """x / max(||x||, 1e-12) along the last axis."""
    return x / torch.linalg.vector_norm(x, dim=-1, keepdim=True).clamp_min(UNIT_EPS)


Rows = TypeVar("Rows", torch.Tensor, np.ndarray)


def gram_schmidt(rows: Iterable[Rows], inner: Callable[[Rows, Rows], Rows], unit_of: Callable[[Rows], Rows]) -> list[Rows]:
    """Gram-Schmidt on `rows` in any arithmetic: row i minus its projections inner(v, b) b on the
    rows b < i, made unit by `unit_of`. The torch module (`orthonormalize`) and the numpy fast path
    (`models.runtime`) are both this one algorithm.

    Each row is orthogonalised twice ("twice is enough", Giraud et al. 2005), which keeps the
    result orthonormal to float32 precision even when the raw rows are nearly parallel.
    """
    done: list[Rows] = []
    for v in rows:
        for _ in range(2):
            for b in done:
                v = v - inner(v, b) * b
        done.append(unit_of(v))
    return done


def orthonormalize(vectors: torch.Tensor) -> torch.Tensor:
    """`gram_schmidt` on the rows of (..., n, d), batched over the leading axes."""
    rows = gram_schmidt(vectors.unbind(dim=-2), lambda v, b: (v * b).sum(dim=-1, keepdim=True), unit)
    return torch.stack(rows, dim=-2)


def mlp(sizes: tuple[int, ...]) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class FusedContext(nn.Module):
    """h' = FiLM(l)(alpha * unit(E(s)) + unit(h0)); FiLM is the identity when `use_language` is False."""

    def __init__(self, config: ModelConfig, use_language: bool) -> None:
        super().__init__()
        hidden = config.hidden_dim
        self.state_encoder = mlp((config.state_dim, hidden, hidden))
        self.no_context = nn.Parameter(torch.randn(hidden) / hidden**0.5)
        self.film = nn.Linear(config.language_dim, 2 * hidden) if use_language else None
        if self.film is not None:
            nn.init.normal_(self.film.weight, std=0.1 / config.language_dim**0.5)
            nn.init.zeros_(self.film.bias)

    def film_terms(self, language: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(gamma, beta), each (..., H), for language embeddings (..., L)."""
        if self.film is None:
            ones = torch.ones(language.shape[:-1] + self.no_context.shape, dtype=self.no_context.dtype)
            return ones, torch.zeros_like(ones)
        gamma_minus_one, beta = self.film(language).chunk(2, dim=-1)
        return 1.0 + gamma_minus_one, beta

    def forward(self, state: torch.Tensor, language: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """h' (B, H) from states (B, D), embeddings (B, L) and gate values (B,)."""
        fused = alpha.unsqueeze(-1) * unit(self.state_encoder(state)) + unit(self.no_context)
        gamma, beta = self.film_terms(language)
        return gamma * fused + beta


class LatentActionModel(nn.Module):
    """LILAC / LILA / no-language latent actions (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        if config.kind not in LATENT_KINDS:
            raise ValueError(f"LatentActionModel kind must be one of {LATENT_KINDS}, got {config.kind!r}")
        self.config = config
        hidden, n, d = config.hidden_dim, config.latent_dim, config.action_dim
        self.context = FusedContext(config, use_language=config.kind != "nolang")
        self.basis_head = mlp((hidden, hidden, n * d))
        self.encoder_head = mlp((hidden + d, hidden, n))

    def gate(self, alpha: torch.Tensor) -> torch.Tensor:
        """The alpha the model uses: the given one for LILAC, 1 for LILA and no-language."""
        return alpha if self.config.kind == "lilac" else torch.ones_like(alpha)

    def fused(self, state: torch.Tensor, language: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """h' (B, H)."""
        return self.context(state, language, self.gate(alpha))

    def bases_from_fused(self, fused: torch.Tensor) -> torch.Tensor:
        """B (B, n, d) with orthonormal rows, from h'."""
        raw = self.basis_head(fused).unflatten(-1, (self.config.latent_dim, self.config.action_dim))
        return orthonormalize(raw)

    def bases(self, state: torch.Tensor, language: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """B (B, n, d), normalised action units."""
        return self.bases_from_fused(self.fused(state, language, alpha))

    @staticmethod
    def decode(bases: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """a_hat = B^T z: (B, n, d), (B, n) -> (B, d)."""
        return torch.einsum("bnd,bn->bd", bases, z)

    def latent(self, fused: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """z = tanh(Encoder([h', a])) (B, n), in [-1, 1]."""
        return torch.tanh(self.encoder_head(torch.cat([fused, action], dim=-1)))

    def forward(
        self, state: torch.Tensor, language: torch.Tensor, alpha: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(a_hat (B, d), loss) for a batch of normalised states and actions: a_hat = B^T z with
        z = `latent`, loss = mean (a_hat - a)^2 (module docstring)."""
        fused = self.fused(state, language, alpha)
        reconstruction = self.decode(self.bases_from_fused(fused), self.latent(fused, action))
        return reconstruction, torch.mean((reconstruction - action) ** 2)


class ImitationPolicy(nn.Module):
    """Language- and correction-aware behaviour cloning (see the module docstring)."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        if config.kind != "imitation":
            raise ValueError(f"ImitationPolicy needs kind 'imitation', got {config.kind!r}")
        self.config = config
        hidden = config.hidden_dim
        self.context = FusedContext(config, use_language=True)
        self.action_head = mlp((hidden, hidden, config.action_dim))
        self.gripper_head = nn.Linear(hidden, 1)

    def forward(
        self,
        state: torch.Tensor,
        language: torch.Tensor,
        alpha: torch.Tensor,
        action: torch.Tensor | None = None,
        gripper: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(a_hat (B, d) normalised, gripper logit (B,), loss): loss = mean (a_hat - a)^2 +
        BCE(logit, gripper) with the targets `action` (B, d) and `gripper` (B,) 0/1, None without them."""
        fused = self.context(state, language, alpha)
        predicted, gripper_logit = self.action_head(fused), self.gripper_head(fused).squeeze(-1)
        if action is None or gripper is None:
            if action is not None or gripper is not None:
                raise ValueError("the imitation loss needs both targets, the action and the gripper; pass both or neither")
            return predicted, gripper_logit, None
        loss = torch.mean((predicted - action) ** 2) + torch.nn.functional.binary_cross_entropy_with_logits(gripper_logit, gripper)
        return predicted, gripper_logit, loss


def build_model(config: ModelConfig) -> LatentActionModel | ImitationPolicy:
    """The module for `config.kind`."""
    return ImitationPolicy(config) if config.kind == "imitation" else LatentActionModel(config)
