"""Properties of the models that must hold exactly, whatever the weights (real torch modules)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lilac_robot.models.networks import ImitationPolicy, LatentActionModel, ModelConfig, build_model, orthonormalize
from lilac_robot.models.runtime import NumpyLatentDecoder, orthonormal_rows

STATE_DIM, LANGUAGE_DIM, BATCH = 38, 384, 64


def _inputs(seed: int, action_dim: int, alpha: float | None = None) -> tuple[torch.Tensor, ...]:
    generator = torch.Generator().manual_seed(seed)
    state = torch.randn(BATCH, STATE_DIM, generator=generator)
    language = torch.nn.functional.normalize(torch.randn(BATCH, LANGUAGE_DIM, generator=generator), dim=-1)
    alphas = (
        torch.tensor([0.0, 0.5, 1.0])[torch.randint(0, 3, (BATCH,), generator=generator)] if alpha is None else torch.full((BATCH,), alpha)
    )
    action = torch.randn(BATCH, action_dim, generator=generator)
    return state, language, alphas, action


def _model(kind: str, action_dim: int, seed: int = 0) -> LatentActionModel:
    torch.manual_seed(seed)
    return LatentActionModel(ModelConfig(kind, STATE_DIM, action_dim, LANGUAGE_DIM, hidden_dim=32))


@pytest.mark.parametrize("kind", ["lilac", "lila", "nolang"])
@pytest.mark.parametrize("action_dim", [6, 7])
def test_bases_are_orthonormal_to_1e5(kind: str, action_dim: int) -> None:
    model = _model(kind, action_dim)
    state, language, alpha, _ = _inputs(1, action_dim)
    with torch.no_grad():
        bases = model.bases(state * 10.0, language, alpha)
    gram = bases @ bases.transpose(-1, -2)
    assert bases.shape == (BATCH, 2, action_dim)
    assert torch.max(torch.abs(gram - torch.eye(2))) < 1e-5


def test_orthonormalize_handles_nearly_parallel_rows() -> None:
    first = torch.randn(100, 1, 7)
    nearly_parallel = torch.cat([first, first + 1e-4 * torch.randn(100, 1, 7)], dim=1)
    gram = orthonormalize(nearly_parallel) @ orthonormalize(nearly_parallel).transpose(-1, -2)
    assert torch.max(torch.abs(gram - torch.eye(2))) < 1e-5
    # The first row keeps its direction (Gram-Schmidt, not an arbitrary rotation of the span).
    cosine = torch.nn.functional.cosine_similarity(orthonormalize(nearly_parallel)[:, 0], first[:, 0], dim=-1)
    assert torch.allclose(cosine, torch.ones(100), atol=1e-6)


@pytest.mark.parametrize("rows", [2, 3])
def test_numpy_gram_schmidt_agrees_with_torch(rows: int) -> None:
    raw = np.random.default_rng(3).normal(size=(rows, 6)).astype(np.float32)
    expected = orthonormalize(torch.as_tensor(raw)[None])[0].numpy()
    np.testing.assert_allclose(orthonormal_rows(raw), expected, atol=1e-6)


@pytest.mark.parametrize("kind", ["lilac", "lila", "nolang"])
def test_zero_latent_gives_exactly_zero_action(kind: str) -> None:
    model = _model(kind, 6)
    state, language, alpha, _ = _inputs(2, 6)
    with torch.no_grad():
        action = model.decode(model.bases(state, language, alpha), torch.zeros(BATCH, 2))
    assert torch.equal(action, torch.zeros(BATCH, 6))


def test_encoder_latent_is_bounded() -> None:
    model = _model("lilac", 6)
    state, language, alpha, action = _inputs(3, 6)
    with torch.no_grad():
        z = model.latent(model.fused(state, language, alpha), action * 1e3)
    assert torch.all(z.abs() <= 1.0)


def test_alpha_zero_bases_are_bitwise_independent_of_the_state() -> None:
    model = _model("lilac", 6)
    _, language, _, _ = _inputs(4, 6)
    one_language = language[:1].expand(BATCH, -1)
    states_a = torch.randn(BATCH, STATE_DIM) * 5.0
    states_b = torch.randn(BATCH, STATE_DIM) * 5.0 + 3.0
    with torch.no_grad():
        bases_a = model.bases(states_a, one_language, torch.zeros(BATCH))
        bases_b = model.bases(states_b, one_language, torch.zeros(BATCH))
        bases_half = model.bases(states_b, one_language, torch.full((BATCH,), 0.5))
    assert torch.equal(bases_a, bases_b)
    assert torch.equal(bases_a, bases_a[:1].expand_as(bases_a))  # same for every state in the batch
    assert not torch.equal(bases_a, bases_half)  # the gate really lets the state in above zero


def test_lila_ignores_the_gate_value() -> None:
    model = _model("lila", 6)
    state, language, _, _ = _inputs(5, 6)
    with torch.no_grad():
        assert torch.equal(model.bases(state, language, torch.zeros(BATCH)), model.bases(state, language, torch.ones(BATCH)))


@pytest.mark.parametrize("kind", ["lilac", "lila", "nolang", "imitation"])
def test_gradients_reach_every_parameter(kind: str) -> None:
    torch.manual_seed(0)
    model = build_model(ModelConfig(kind, STATE_DIM, 7, LANGUAGE_DIM, hidden_dim=32))
    state, language, alpha, action = _inputs(6, 7)
    if isinstance(model, ImitationPolicy):
        _, _, loss = model(state, language, alpha, action, (action[:, 0] > 0).float())
    else:
        _, loss = model(state, language, alpha, action)
    loss.backward()
    for name, parameter in model.named_parameters():
        assert parameter.grad is not None, name
        assert torch.any(parameter.grad != 0), name


def test_the_models_return_their_own_loss() -> None:
    """forward(s, l, alpha, targets) -> (predictions, loss): the loss is the module docstring's."""
    state, language, alpha, action = _inputs(9, 7)
    latent = _model("lilac", 7)
    with torch.no_grad():
        reconstruction, loss = latent(state, language, alpha, action)
    assert torch.equal(loss, torch.mean((reconstruction - action) ** 2))
    torch.manual_seed(1)
    policy = ImitationPolicy(ModelConfig("imitation", STATE_DIM, 7, LANGUAGE_DIM, hidden_dim=32))
    closed = (action[:, 0] > 0).float()
    with torch.no_grad():
        predicted, logit, loss = policy(state, language, alpha, action, closed)
        assert policy(state, language, alpha)[2] is None  # run time: no targets, no loss
    expected = torch.mean((predicted - action) ** 2) + torch.nn.functional.binary_cross_entropy_with_logits(logit, closed)
    assert torch.equal(loss, expected)
    with pytest.raises(ValueError, match="both targets"):
        policy(state, language, alpha, action)


@pytest.mark.parametrize("kind", ["lilac", "lila", "nolang"])
def test_numpy_fast_path_matches_the_torch_module(kind: str) -> None:
    model = _model(kind, 6).eval()
    decoder = NumpyLatentDecoder(model)
    state, language, alpha, _ = _inputs(7, 6)
    with torch.no_grad():
        reference = model.bases(state, language, alpha).numpy()
    for i in range(8):
        fast = decoder.bases(state[i].numpy(), decoder.condition(language[i].numpy(), float(alpha[i])))
        np.testing.assert_allclose(fast, reference[i], atol=2e-5)


def test_numpy_decoder_follows_a_deeper_network_and_refuses_another_activation() -> None:
    """The fast path is built from the module's own layers: a three-layer basis head still agrees
    with the torch module, and a head it could not mirror (tanh) is refused, not misread."""
    from lilac_robot.models.networks import mlp

    model = _model("lilac", 6, seed=4).eval()
    torch.manual_seed(5)
    model.basis_head = mlp((32, 32, 32, 2 * 6))
    decoder = NumpyLatentDecoder(model)
    state, language, alpha, _ = _inputs(8, 6)
    with torch.no_grad():
        reference = model.bases(state, language, alpha).numpy()
    for i in range(8):
        fast = decoder.bases(state[i].numpy(), decoder.condition(language[i].numpy(), float(alpha[i])))
        np.testing.assert_allclose(fast, reference[i], atol=2e-5)
    model.basis_head = torch.nn.Sequential(torch.nn.Linear(32, 32), torch.nn.Tanh(), torch.nn.Linear(32, 12))
    with pytest.raises(ValueError, match="Linear, ReLU"):
        NumpyLatentDecoder(model)


def test_state_vector_agrees_with_episode_states() -> None:
    from lilac_robot.models.features import episode_states, state_vector
    from lilac_robot.models.synthetic import synthetic_episodes
    from lilac_robot.robot.base import Observation

    episode = synthetic_episodes(seed=5, per_task=1, per_correction=0, steps=6)[0]
    states = episode_states(episode, state_features="absolute")
    for t in range(episode.num_steps):
        observation = Observation(
            0.0,
            episode.joint_positions[t],
            np.zeros(7),
            episode.ee_position[t],
            -episode.ee_quat[t],
            float(episode.gripper_width[t]),
            {n: episode.object_positions[t, i] for i, n in enumerate(episode.object_names)},
        )
        # -q is the same rotation: the state must not change.
        np.testing.assert_allclose(state_vector(observation, episode.object_names, "absolute"), states[t], atol=1e-12)
    with pytest.raises(KeyError, match="banana"):
        state_vector(Observation(0.0, np.zeros(7), np.zeros(7), np.zeros(3), np.array([1.0, 0, 0, 0]), 0.0), ("banana",), "absolute")
