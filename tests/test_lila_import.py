"""The LILA importer: restricted unpickling, conversion of hand-made and real demonstrations, bad input."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.data.lila import GRIP_MARKER, SPLIT_FOLDERS, convert_lila, read_lila
from lilac_robot.data.lila_twin import demonstration_layout
from lilac_robot.data.safe_pickle import load_restricted_pickle
from lilac_robot.errors import UserInputError
from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.kinematics import tcp_pose
from lilac_robot.world.arm import HOME_JOINT_POSITIONS
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS


class _OpensAFile:
    """A hand-made malicious payload: unpickling it calls open(path, "w"), creating the file."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (str(self.path), "w"))


def test_malicious_pickle_is_refused_and_its_payload_never_runs(tmp_path: Path):
    marker = tmp_path / "payload-ran"
    payload = pickle.dumps([np.zeros(3), _OpensAFile(marker)])
    # The payload is live: a plain unpickler runs it.
    pickle.loads(payload).pop().close()
    assert marker.exists()
    marker.unlink()
    (tmp_path / "evil.pkl").write_bytes(payload)
    with pytest.raises(UserInputError, match=r"asks to load (builtins|io)\.open.*nothing from the file was run"):
        load_restricted_pickle(tmp_path / "evil.pkl")
    assert not marker.exists()


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_plain_numpy_pickles_load_at_every_protocol(tmp_path: Path, protocol: int):
    arrays = [np.arange(21, dtype=float), "<GRIP>", np.ones((2, 3), dtype=np.float32), np.float64(2.5)]
    (tmp_path / "ok.pkl").write_bytes(pickle.dumps(arrays, protocol=protocol))
    loaded = load_restricted_pickle(tmp_path / "ok.pkl")
    np.testing.assert_array_equal(loaded[0], arrays[0])
    np.testing.assert_array_equal(loaded[2], arrays[2])
    assert loaded[1] == "<GRIP>" and loaded[3] == 2.5


def _demo_states(num_steps: int, seed: int) -> np.ndarray:
    """A smooth joint path from the home pose, as 21-D LILA states (q, dq, tau)."""
    rng = np.random.default_rng(seed)
    q = HOME_JOINT_POSITIONS + np.cumsum(rng.normal(scale=0.01, size=(num_steps, 7)), axis=0)
    return np.concatenate([q, np.zeros((num_steps, 14))], axis=1)


def _write_mini_lila(root: Path, demos_per_task: int = 2) -> dict[tuple[str, str, int], np.ndarray]:
    """A LILA-shaped folder of hand-made demonstrations: close at step 3, open at step 7."""
    states = {}
    for split, folder in SPLIT_FOLDERS.items():
        (root / folder).mkdir(parents=True)
        for task in TASK_IDS:
            demos, lines = [], []
            for i in range(demos_per_task):
                s = _demo_states(10, seed=len(states))
                states[(split, task, i)] = s
                demos.append([*s[:3], GRIP_MARKER, *s[3:7], GRIP_MARKER, *s[7:]])
                lines.append(json.dumps({"id": i, "language": [f"do {task} number {i}", f"please {task}"]}))
            (root / folder / f"{task}.pkl").write_bytes(pickle.dumps(demos))
            (root / folder / f"{task}.jsonl").write_text("\n".join(lines) + "\n")
    return states


def test_hand_made_demonstrations_convert_step_for_step(tmp_path: Path):
    states = _write_mini_lila(tmp_path)
    episodes = convert_lila(read_lila(tmp_path))
    assert len(episodes) == 2 * 2 * len(TASK_IDS)
    episode = next(e for e in episodes if e.intent == "pick-banana" and e.metadata["split"] == "il")
    q = states[("il", "pick-banana", 0)][:, :7]
    position, _ = tcp_pose(q)
    np.testing.assert_allclose(episode.joint_positions, q)
    np.testing.assert_allclose(episode.ee_position, position)
    np.testing.assert_allclose(episode.actions_joint_delta[:-1], np.diff(q, axis=0))
    np.testing.assert_allclose(episode.actions_ee_delta[:-1, :3], np.diff(position, axis=0))
    assert episode.gripper_command.tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    assert episode.metadata["grip_marker_steps"] == [3, 7]
    assert [u.text for u in episode.utterances] == ["do pick-banana number 0", "please pick-banana"]
    assert all(u.intent == "pick-banana" and u.alpha == 1.0 for u in episode.utterances)
    # The banana waits where the twin puts it (its estimate: the grasp point), rides with the tool
    # while closed, and stays where it was let go; the basket stands where the twin puts the release point.
    world = World()
    world.reset_to_layout(demonstration_layout(episode))
    banana = episode.object_positions[:, TRACKED_OBJECTS.index("banana")]
    np.testing.assert_allclose(banana[:4], np.broadcast_to(world.object_pose("banana")[0], (4, 3)))
    np.testing.assert_allclose(banana[3:8] - banana[3], position[3:8] - position[3], atol=1e-12)
    np.testing.assert_allclose(banana[7:], np.broadcast_to(banana[7], (3, 3)))
    placed = episode.metadata["twin_placements"]["banana"]
    np.testing.assert_allclose(placed[:2], position[3, :2])  # the banana's centre under the grasp point
    basket = episode.object_positions[:, TRACKED_OBJECTS.index("basket")]
    np.testing.assert_allclose(basket, np.broadcast_to(world.object_pose("basket")[0], (10, 3)))
    assert episode.metadata["object_position_methods"]["basket"] == "release"


def test_real_lila_counts_splits_and_sentences(lila_dir: Path):
    demos = read_lila(lila_dir)
    episodes = convert_lila(demos)
    counts = {(split, task): 0 for split in SPLIT_FOLDERS for task in TASK_IDS}
    for episode in episodes:
        counts[(episode.metadata["split"], episode.intent)] += 1
    assert counts == {(split, task): 15 if split == "lila" else 30 for split in SPLIT_FOLDERS for task in TASK_IDS}
    # Every crowd-sourced sentence is kept, in order, as an instruction of the demonstration's task.
    first = next(e for e in episodes if e.intent == "pour-coffee" and e.metadata["split"] == "lila")
    line = (lila_dir / "lila-demonstrations-mturk" / "pour-coffee.jsonl").read_text().splitlines()[0]
    assert [u.text for u in first.utterances] == json.loads(line)["language"]
    for episode in episodes:
        assert episode.control_rate_hz == 10.0 and episode.source == "lila-import"
        toggles = len(episode.metadata["grip_marker_steps"])
        assert int(episode.gripper_command[-1]) == toggles % 2


def test_real_lila_object_estimates_agree_within_their_task(lila_dir: Path):
    episodes = convert_lila(read_lila(lila_dir))
    for task in TASK_IDS:
        carried = TRACKED_OBJECTS.index(TASK_SPECS[task].carried)
        grasped = [
            e.object_positions[0, carried]
            for e in episodes
            if e.intent == task and e.metadata["object_position_methods"][TASK_SPECS[task].carried] == "grasp"
        ]
        assert len(grasped) >= 10, task
        spread = np.linalg.norm(np.stack(grasped) - np.median(grasped, axis=0), axis=1)
        assert np.max(spread) <= 0.10 and np.median(spread) < 0.05, task


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", "data", *args], capture_output=True, text=True)


def test_cli_imports_real_lila_and_info_shows_the_splits(lila_dir: Path, tmp_path: Path):
    result = _cli("import-lila", str(lila_dir), "--out", str(tmp_path / "lila"))
    assert result.returncode == 0, result.stderr
    info = json.loads(_cli("info", str(tmp_path / "lila"), "--json").stdout)
    assert info["episodes"] == 225
    assert info["by_intent"] == {task: 45 for task in TASK_IDS}
    assert info["by_split"] == {"lila": 75, "il": 150}
    manifest = json.loads((tmp_path / "lila" / "dataset.json").read_text())
    assert manifest["splits"] == {"lila": 75, "il": 150}


def test_bad_lila_folders_exit_two_and_leave_nothing(tmp_path: Path):
    out = tmp_path / "out"
    result = _cli("import-lila", str(tmp_path / "missing"), "--out", str(out))
    assert result.returncode == 2 and "is not a folder" in result.stderr and not out.exists()
    (tmp_path / "empty").mkdir()
    result = _cli("import-lila", str(tmp_path / "empty"), "--out", str(out))
    assert result.returncode == 2 and "has no lila-demonstrations-mturk/ folder" in result.stderr and not out.exists()
    _write_mini_lila(tmp_path / "mini")
    jsonl = tmp_path / "mini" / "il-demonstrations-mturk" / "pour-cereal.jsonl"
    jsonl.write_text(jsonl.read_text().splitlines()[0] + "\n")  # one sentence list for two demonstrations
    result = _cli("import-lila", str(tmp_path / "mini"), "--out", str(out))
    assert result.returncode == 2 and "pour-cereal.jsonl has sentences for 1 demonstration ids" in result.stderr
    result = _cli("import-lila", str(tmp_path / "mini"), "--out", str(out), "--tasks", "pick-apple")
    assert result.returncode == 2 and "unknown task id 'pick-apple'" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "mini"]


def test_mismatched_demonstration_lengths_are_refused(tmp_path: Path):
    _write_mini_lila(tmp_path)
    pkl = tmp_path / "lila-demonstrations-mturk" / "pick-cereal.pkl"
    demos = pickle.loads(pkl.read_bytes())
    demos[1][4] = np.zeros(14)  # a step with 14 numbers instead of 21
    pkl.write_bytes(pickle.dumps(demos))
    with pytest.raises(UserInputError, match=r"pick-cereal.pkl demonstration 1 step 3 is an array of shape \(14,\)"):
        read_lila(tmp_path)


def test_existing_output_is_left_untouched(lila_dir: Path, tmp_path: Path):
    out = tmp_path / "lila"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = _cli("import-lila", str(lila_dir), "--out", str(out))
    assert result.returncode == 2 and "already exists" in result.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
