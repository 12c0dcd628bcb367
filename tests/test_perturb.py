"""Perturbed demonstrations (DART-style data for latent actions) and TCP-relative object features."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lilac_robot.data.generate import _Worker

from lilac_robot.data.generation_plan import GenerationPlan, plan_jobs
from lilac_robot.data.perturbation import PERTURB_BURST_S, PERTURB_PHASES, PERTURB_SPEED_M_S, Perturbation
from lilac_robot.models.features import episode_states, state_vector
from lilac_robot.models.samples import build_samples, supervised_steps
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import displaced_object_features
from lilac_robot.robot.base import Observation
from lilac_robot.world.objects import TRACKED_OBJECTS


def test_burst_schedule_perturbs_about_the_asked_fraction_of_free_space_steps_only() -> None:
    perturbation = Perturbation(0.2, 10.0, np.random.default_rng(3))
    pushes = [perturbation.twist(step, "approach") for step in range(40000)]
    fraction = np.mean([p is not None for p in pushes])
    assert 0.18 < fraction < 0.22
    speeds = [np.linalg.norm(p[:3]) for p in pushes if p is not None]
    assert PERTURB_SPEED_M_S[0] - 1e-12 <= min(speeds) and max(speeds) <= PERTURB_SPEED_M_S[1] + 1e-12
    lengths = [stop - start for start, stop in perturbation.bursts]
    assert min(lengths) >= round(PERTURB_BURST_S[0] * 10) and max(lengths) <= round(PERTURB_BURST_S[1] * 10)
    assert sum(lengths) == sum(p is not None for p in pushes)

    careful = Perturbation(0.9, 10.0, np.random.default_rng(3))
    assert all(careful.twist(step, "descend") is None for step in range(500))
    assert "descend" not in PERTURB_PHASES and "close" not in PERTURB_PHASES
    off = Perturbation(0.0, 10.0, np.random.default_rng(3))
    assert all(off.twist(step, "approach") is None for step in range(500))


def test_training_samples_leave_out_the_pushed_steps() -> None:
    episodes = synthetic_episodes(seed=2, per_task=1, per_correction=0, steps=12)
    pushed = dataclasses.replace(episodes[0], metadata={**episodes[0].metadata, "perturbed_steps": [[2, 5], [9, 10]]})
    keep = supervised_steps(pushed)
    assert keep.tolist() == [i not in (2, 3, 4, 9) for i in range(12)]
    plain = build_samples([episodes[0]], "ee-delta", TRACKED_OBJECTS, need_language=True, state_features="absolute")
    samples = build_samples([pushed], "ee-delta", TRACKED_OBJECTS, need_language=True, state_features="absolute")
    assert samples.num_steps == plain.num_steps - 4
    np.testing.assert_array_equal(samples.actions, plain.actions[keep])
    np.testing.assert_array_equal(samples.states, plain.states[keep])


def test_an_episode_labelled_by_its_interventions_trains_only_on_them() -> None:
    """A person's takeover recording (HG-DAgger): the steps the model under test drove are not
    supervision; the steps the person drove are, minus any pushed ones."""
    episode = synthetic_episodes(seed=3, per_task=1, per_correction=0, steps=10)[0]
    flags = np.zeros(10, dtype=bool)
    flags[3:8] = True
    taken_over = dataclasses.replace(
        episode, intervention=flags, metadata={**episode.metadata, "labels": "intervention", "perturbed_steps": [[7, 9]]}
    )
    assert supervised_steps(taken_over).tolist() == [i in (3, 4, 5, 6) for i in range(10)]
    relabelled = dataclasses.replace(episode, intervention=flags, metadata={**episode.metadata, "labels": "expert"})
    assert supervised_steps(relabelled).all()  # the expert labelled every state: intervention is only a note
    samples = build_samples([taken_over], "ee-delta", TRACKED_OBJECTS, need_language=True, state_features="absolute")
    np.testing.assert_array_equal(samples.actions, episode.actions_ee_delta[3:7])


def test_tcp_relative_features_are_object_offsets_and_agree_per_step() -> None:
    episode = synthetic_episodes(seed=5, per_task=1, per_correction=0, steps=6)[0]
    absolute = episode_states(episode, state_features="absolute")
    relative = episode_states(episode, state_features="tcp-relative")
    np.testing.assert_array_equal(relative[:, :17], absolute[:, :17])
    offsets = absolute[:, 17:].reshape(episode.num_steps, -1, 3) - absolute[:, None, 7:10]
    np.testing.assert_allclose(relative[:, 17:], offsets.reshape(episode.num_steps, -1), atol=1e-12)
    for t in range(episode.num_steps):
        observation = Observation(
            0.0,
            episode.joint_positions[t],
            np.zeros(7),
            episode.ee_position[t],
            episode.ee_quat[t],
            float(episode.gripper_width[t]),
            {n: episode.object_positions[t, i] for i, n in enumerate(episode.object_names)},
        )
        np.testing.assert_allclose(state_vector(observation, episode.object_names, "tcp-relative"), relative[t], atol=1e-12)
    with pytest.raises(ValueError, match="state features"):
        episode_states(episode, state_features="polar")


def test_a_perturbed_demonstration_succeeds_and_records_its_pushes_in_free_space() -> None:
    """Real MuJoCo generation of one pick-banana demonstration with many pushes."""
    plan = GenerationPlan(tasks=("pick-banana",), demos_per_task=1, corrections_per_intent=0, perturb=0.5, seed=4)
    job = plan_jobs(plan)[0]
    episode = _Worker(plan).run(job)[0]
    bursts = episode.metadata["perturbed_steps"]
    assert episode.metadata["success"], episode.metadata["failure_cause"]
    assert bursts, "a 0.5 perturbation fraction pushed nothing"
    phase_starts = episode.metadata["phase_starts"]
    phase_at = {}
    for (start, phase), following in zip(phase_starts, phase_starts[1:] + [[episode.num_steps, None]]):
        phase_at.update({step: phase for step in range(start, following[0])})
    assert phase_at[bursts[0][0]] in PERTURB_PHASES and all(phase_at[start] in PERTURB_PHASES for start, _ in bursts)
    unpushed = _Worker(dataclasses.replace(plan, perturb=0.0)).run(job)[0]
    assert unpushed.metadata["perturbed_steps"] == []
    assert unpushed.num_steps != episode.num_steps or not np.allclose(unpushed.ee_position, episode.ee_position)


@pytest.mark.parametrize("state_features", ["tcp-relative", "tcp-log"])
def test_dart_moves_the_object_features_as_a_displaced_tcp_would(state_features: str) -> None:
    """DART's perturbation of the TCP (training.displaced_object_features) gives the object
    features `episode_states` computes for the displaced TCP, compressed or not."""
    episode = synthetic_episodes(seed=6, per_task=1, per_correction=0, steps=8)[0]
    delta = np.random.default_rng(0).normal(scale=0.02, size=(episode.num_steps, 3))
    before = episode_states(episode, state_features=state_features)
    episode.ee_position = episode.ee_position + delta
    after = episode_states(episode, state_features=state_features)
    moved = displaced_object_features(torch.as_tensor(before[:, 17:]), torch.as_tensor(delta), state_features == "tcp-log")
    np.testing.assert_allclose(moved.numpy(), after[:, 17:], atol=1e-9)
    assert np.abs(after[:, 17:] - before[:, 17:]).max() > 0.01  # the displacement moved them
