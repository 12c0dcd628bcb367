"""The HDF5 dataset: round trips, crash safety under SIGKILL, refusing newer or corrupt files."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from lilac_robot.data.actions import canonical_quaternions, ee_delta_actions, joint_delta_actions
from lilac_robot.data.dataset import SCHEMA_VERSION, EpisodeWriter, episode_files, read_episodes
from lilac_robot.data.episode import Episode, make_utterance
from lilac_robot.errors import UserInputError

OBJECTS = ("banana", "basket")


def make_episode(num_steps: int = 6, seed: int = 0, intent: str = "left") -> Episode:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(num_steps, 7))
    position = rng.normal(size=(num_steps, 3))
    quat = canonical_quaternions(rng.normal(size=(num_steps, 4)))
    return Episode(
        intent=intent,
        source="expert",
        control_rate_hz=10.0,
        object_names=OBJECTS,
        utterances=[make_utterance("go left", "left"), make_utterance("move to the left", "left")],
        joint_positions=q,
        ee_position=position,
        ee_quat=quat,
        gripper_width=rng.uniform(0, 0.08, num_steps),
        gripper_command=(rng.uniform(size=num_steps) > 0.5).astype(float),
        object_positions=rng.normal(size=(num_steps, len(OBJECTS), 3)),
        actions_ee_delta=ee_delta_actions(position, quat),
        actions_joint_delta=joint_delta_actions(q),
        seed=seed,
        metadata={"task_phase": "approach", "split": "test"},
    )


def assert_same(a: Episode, b: Episode) -> None:
    assert (a.intent, a.source, a.control_rate_hz, a.object_names, a.seed, a.metadata) == (
        b.intent,
        b.source,
        b.control_rate_hz,
        b.object_names,
        b.seed,
        b.metadata,
    )
    assert a.utterances == b.utterances
    for name in (
        "joint_positions",
        "ee_position",
        "ee_quat",
        "gripper_width",
        "gripper_command",
        "object_positions",
        "actions_ee_delta",
        "actions_joint_delta",
    ):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.intervention is None) == (b.intervention is None)
    np.testing.assert_array_equal(a.intervened, b.intervened)


def test_round_trip_keeps_every_field_and_the_order(tmp_path: Path):
    episodes = [make_episode(seed=s, num_steps=4 + s) for s in range(3)]
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        for episode in episodes:
            writer.write(episode)
    for written, read in zip(episodes, read_episodes(tmp_path / "ds"), strict=True):
        assert_same(written, read)


def test_intervention_flags_and_labels_round_trip_and_bad_ones_are_refused(tmp_path: Path):
    flagged = dataclasses.replace(
        make_episode(num_steps=5), intervention=np.array([False, True, True, False, False]), metadata={"labels": "intervention"}
    )
    plain = make_episode(num_steps=4, seed=1)
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        flagged_path = writer.write(flagged)
        writer.write(plain)
    read_flagged, read_plain = read_episodes(tmp_path / "ds")
    assert_same(flagged, read_flagged)
    assert read_flagged.labels == "intervention" and read_plain.labels == "executed"
    assert read_plain.intervention is None and not read_plain.intervened.any()
    with h5py.File(flagged_path, "r") as handle:
        assert handle["actions/intervention"][()].tolist() == [0, 1, 1, 0, 0]

    for bad, problem in [
        (dataclasses.replace(plain, intervention=np.array([True, False])), "intervention flags"),
        (dataclasses.replace(plain, intervention=np.array([0.5, 0, 0, 0])), "intervention flags"),
        (dataclasses.replace(plain, metadata={"labels": "guessed"}), "labels"),
        (dataclasses.replace(plain, metadata={"labels": "intervention"}), "no supervision"),
    ]:
        with pytest.raises(UserInputError, match=problem):
            bad.validate()


def test_file_opens_with_plain_h5py_in_the_documented_layout(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        path = writer.write(make_episode(num_steps=5))
    with h5py.File(path, "r") as handle:
        assert handle.attrs["schema_version"] == SCHEMA_VERSION
        assert handle["obs/joint_positions"].shape == (5, 7)
        assert handle["obs/object_positions_base"].shape == (5, 2, 3)
        assert handle["actions/ee_delta"].shape == (5, 6)
        assert handle["language/text"].asstr()[0] == "go left"


def test_appending_continues_numbering_and_refuses_other_object_order(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        writer.write(make_episode(seed=1))
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        writer.write(make_episode(seed=2))
    assert [e.seed for e in read_episodes(tmp_path / "ds")] == [1, 2]
    with pytest.raises(UserInputError, match="tracks objects"):
        with EpisodeWriter(tmp_path / "ds", ("basket", "banana")):
            pass


def test_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS):
        with pytest.raises(UserInputError, match="another process"):
            with EpisodeWriter(tmp_path / "ds", OBJECTS):
                pass


def test_episode_with_mismatched_lengths_is_refused_and_nothing_is_written(tmp_path: Path):
    bad = make_episode(num_steps=6)
    bad.ee_position = bad.ee_position[:5]
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        with pytest.raises(UserInputError, match="ee_position of shape"):
            writer.write(bad)
    assert read_episodes(tmp_path / "ds") == []
    assert list((tmp_path / "ds" / "episodes").iterdir()) == []


def test_unknown_intent_is_refused(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        with pytest.raises(UserInputError, match="unknown intent id 'pick-apple'"):
            writer.write(make_episode(intent="pick-apple"))


def test_newer_schema_version_names_the_file(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        path = writer.write(make_episode())
    with h5py.File(path, "r+") as handle:
        handle.attrs["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(UserInputError, match=f"{path.name} uses dataset schema version {SCHEMA_VERSION + 1}, newer"):
        read_episodes(tmp_path / "ds")


def test_truncated_file_names_the_file_and_the_problem(tmp_path: Path):
    with EpisodeWriter(tmp_path / "ds", OBJECTS) as writer:
        writer.write(make_episode())
        path = writer.write(make_episode(num_steps=50))
    payload = path.read_bytes()
    path.write_bytes(payload[: len(payload) // 2])
    with pytest.raises(UserInputError, match=rf"{path.name} is corrupt or truncated"):
        read_episodes(tmp_path / "ds")


def test_missing_folder_and_foreign_folder_are_refused(tmp_path: Path):
    with pytest.raises(UserInputError, match="does not exist"):
        read_episodes(tmp_path / "nope")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("x")
    with pytest.raises(UserInputError, match="no dataset.json"):
        read_episodes(tmp_path / "foreign")
    with pytest.raises(UserInputError, match="not a lilac-robot dataset"):
        with EpisodeWriter(tmp_path / "foreign", OBJECTS):
            pass
    assert sorted(p.name for p in (tmp_path / "foreign").iterdir()) == ["notes.txt"]


_WRITER_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests_dir!r})
    from pathlib import Path
    from test_dataset import OBJECTS, make_episode
    from lilac_robot.data.dataset import EpisodeWriter
    with EpisodeWriter(Path({dataset!r}), OBJECTS) as writer:
        for seed in range(3):
            writer.write(make_episode(seed=seed))
            print("finished", seed, flush=True)
        # A large episode, so the kill lands while its temporary file is being written.
        writer.write(make_episode(seed=99, num_steps=150_000))
        print("finished", 99, flush=True)
    """
)


def test_sigkill_mid_write_loses_only_the_episode_in_progress(tmp_path: Path):
    dataset = tmp_path / "ds"
    script = _WRITER_SCRIPT.format(tests_dir=str(Path(__file__).parent), dataset=str(dataset))
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    finished = [process.stdout.readline().split()[1] for _ in range(3)]
    assert finished == ["0", "1", "2"]
    deadline = time.monotonic() + 30
    while not list((dataset / "episodes").glob(".*.tmp")):  # the big episode's temporary file exists
        assert time.monotonic() < deadline, "the writer never started the large episode"
        time.sleep(0.001)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL

    survivors = read_episodes(dataset)
    assert [e.seed for e in survivors] == [0, 1, 2]
    for survivor in survivors:
        assert_same(survivor, make_episode(seed=survivor.seed))
    # The next writer cleans the dead writer's temporary file and appends after the survivors.
    with EpisodeWriter(dataset, OBJECTS) as writer:
        writer.write(make_episode(seed=3))
    assert not list((dataset / "episodes").glob(".*.tmp"))
    assert [e.seed for e in read_episodes(dataset)] == [0, 1, 2, 3]
    assert [p.name for p in episode_files(dataset)] == ["000000.hdf5", "000001.hdf5", "000002.hdf5", "000003.hdf5"]


def test_actions_are_differences_of_the_recorded_states():
    episode = make_episode(num_steps=5)
    np.testing.assert_allclose(episode.actions_joint_delta[:-1], np.diff(episode.joint_positions, axis=0))
    np.testing.assert_array_equal(episode.actions_joint_delta[-1], 0.0)
    # Integrating the rotation-vector deltas reproduces the next orientation.
    from scipy.spatial.transform import Rotation

    rotations = Rotation.from_quat(episode.ee_quat[:, [1, 2, 3, 0]])
    for t in range(4):
        predicted = Rotation.from_rotvec(episode.actions_ee_delta[t, 3:]) * rotations[t]
        assert (predicted * rotations[t + 1].inv()).magnitude() < 1e-9
