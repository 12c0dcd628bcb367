"""LeRobot datasets in and out: `lilac data export --format lerobot` and `lilac data import-lerobot`.

Real components: a dataset generated here by the scripted expert in MuJoCo, the real command line,
pyarrow reading the files back, PyAV decoding the videos, and lerobot-doctor (a LeRobot dataset
checker that does not depend on the lerobot package) checking the layout.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from lilac_robot.cli import main
from lilac_robot.data.dataset import EpisodeWriter, read_episodes
from lilac_robot.data.episode import PER_STEP_ROW_SHAPES
from lilac_robot.data.lerobot_format import ACTION_NAMES, STATE_NAMES
from lilac_robot.intents import TASK_IDS
from lilac_robot.world.objects import TRACKED_OBJECTS

pytestmark = pytest.mark.xdist_group("mujoco-generate")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "data"
    assert (
        main(
            [
                "data",
                "generate",
                "--tasks",
                "pick-banana",
                "--demos-per-task",
                "1",
                "--corrections-per-intent",
                "1",
                "--utterances-per-episode",
                "2",
                "--workers",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def exported(dataset: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("lerobot") / "export"
    assert main(["data", "export", str(dataset), "--format", "lerobot", "--out", str(out)]) == 0
    return out


def _info_json(path: Path, capsys) -> dict:
    assert main(["data", "info", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_export_writes_the_v3_layout_with_every_count_and_correction(dataset: Path, exported: Path, capsys) -> None:
    info = json.loads((exported / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["video_path"] is None
    parquets = sorted(str(p.relative_to(exported)) for p in exported.rglob("*.parquet"))
    assert parquets == ["data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/tasks.parquet"]
    frames = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    episodes = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    tasks = pq.read_table(exported / "meta/tasks.parquet")
    summary = _info_json(dataset, capsys)
    assert info["total_episodes"] == len(episodes) == summary["episodes"]
    assert info["total_frames"] == frames.num_rows == summary["steps"]["total"]
    assert info["total_tasks"] == tasks.num_rows
    assert set(info["features"]) == set(frames.column_names)
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert info["features"][name]["shape"] == [1]
    assert info["features"]["observation.state"]["names"] == list(STATE_NAMES)
    assert info["features"]["action"]["names"] == list(ACTION_NAMES)
    assert frames.schema.field("observation.state").type == pa.list_(pa.float32(), len(STATE_NAMES))
    assert frames.column("index").to_pylist() == list(range(frames.num_rows))
    assert not any(frames.column("intervention").to_pylist())
    stats = json.loads((exported / "meta/stats.json").read_text())
    assert {"min", "max", "mean", "std", "count", "q01", "q50", "q99"} <= set(stats["action"])
    assert stats["observation.state"]["count"] == [frames.num_rows]

    source = read_episodes(dataset)
    events = frames.column("language_events").to_pylist()
    timestamps = frames.column("timestamp").to_pylist()
    episode_of_frame = frames.column("episode_index").to_pylist()
    corrections = [i for i, e in enumerate(source) if e.intent not in TASK_IDS]
    assert len(corrections) == 8  # every pure correction of pick-banana
    for index, (episode, meta) in enumerate(zip(source, episodes, strict=True)):
        rows = [r for r, e in enumerate(episode_of_frame) if e == index]
        assert meta["length"] == episode.num_steps == len(rows)
        assert [meta["dataset_from_index"], meta["dataset_to_index"]] == [rows[0], rows[-1] + 1]
        assert meta["tasks"] == [episode.utterances[0].text]
        said = [(timestamps[r], row["content"]) for r in rows for row in events[r]]
        if index in corrections:  # the correction is said at its first step, timestamp 0 of its episode
            assert said == [(0.0, episode.utterances[0].text)]
            assert all(row["style"] == "interjection" and row["role"] == "user" for row in events[rows[0]])
        else:
            assert said == []
    persistent = frames.column("language_persistent").to_pylist()
    assert [row["content"] for row in persistent[0]] == [u.text for u in source[0].utterances]


def test_lerobot_doctor_accepts_the_layout(exported: Path) -> None:
    doctor = shutil.which("lerobot-doctor", path=str(Path(sys.executable).parent))
    assert doctor is not None, "lerobot-doctor is a dev dependency (pip install -e '.[dev]')"
    report = json.loads(subprocess.run([doctor, "check", str(exported), "--json"], capture_output=True, text=True, check=False).stdout)
    assert report["codebase_version"] == "v3.0" and report["total_frames"] > 0
    checks = {check["name"]: check["messages"] for check in report["checks"]}
    for name in ("Metadata & Format Compliance", "Temporal Consistency", "Video Integrity", "Per-Episode Summary"):
        assert all(m["severity"] == "PASS" for m in checks[name]), (name, checks[name])
    failures = [m["message"] for messages in checks.values() for m in messages if m["severity"] == "FAIL"]
    # lerobot-doctor 0.2 expects every frame of a column to have one shape; LeRobot's event column is
    # sparse by design (rows only on the frame an event fires), so that check alone disagrees.
    assert failures and all("language_events" in message for message in failures), failures


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_round_trip_gives_the_same_arrays(dataset: Path, dtype: str, tmp_path: Path) -> None:
    assert main(["data", "export", str(dataset), "--format", "lerobot", "--out", str(tmp_path / "lerobot"), "--dtype", dtype]) == 0
    assert main(["data", "import-lerobot", str(tmp_path / "lerobot"), "--out", str(tmp_path / "back")]) == 0
    original, back = read_episodes(dataset), read_episodes(tmp_path / "back")
    assert len(original) == len(back)
    for before, after in zip(original, back, strict=True):
        assert (after.intent, after.source, after.seed, after.control_rate_hz, after.utterances, after.metadata) == (
            before.intent,
            before.source,
            before.seed,
            before.control_rate_hz,
            before.utterances,
            before.metadata,
        )
        for name in PER_STEP_ROW_SHAPES:
            expected = getattr(before, name)
            if dtype == "float32":  # every number rounded to float32 once, nothing else
                expected = expected.astype(np.float32).astype(np.float64)
            assert np.array_equal(getattr(after, name), expected), name


def test_a_foreign_franka_dataset_gets_fk_poses_and_derived_actions(dataset: Path, exported: Path, tmp_path: Path) -> None:
    # A dataset as another lab's recorder writes it: joints only, unnamed, one task string per episode.
    foreign = tmp_path / "foreign"
    shutil.copytree(exported, foreign)
    frames = pq.read_table(foreign / "data/chunk-000/file-000.parquet")
    joints = np.asarray(frames.column("observation.state").to_pylist())[:, :7]
    frames = frames.select(["timestamp", "frame_index", "episode_index", "index", "task_index", "language_events"])
    frames = frames.append_column("observation.state", pa.FixedSizeListArray.from_arrays(pa.array(joints.reshape(-1), pa.float32()), 7))
    pq.write_table(frames, foreign / "data/chunk-000/file-000.parquet")
    meta = pq.read_table(foreign / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(
        meta.select([c for c in meta.column_names if not c.startswith("lilac/")]), foreign / "meta/episodes/chunk-000/file-000.parquet"
    )
    info = json.loads((foreign / "meta/info.json").read_text())
    info["features"] = {k: v for k, v in info["features"].items() if k in frames.column_names}
    info["features"]["observation.state"] = {"dtype": "float32", "shape": [7], "names": None}
    (foreign / "meta/info.json").write_text(json.dumps(info))
    (foreign / "meta/lilac_dataset.json").unlink()
    source = read_episodes(dataset)
    intent_map = tmp_path / "intents.json"
    intent_map.write_text(json.dumps({e.utterances[0].text: e.intent for e in source}))

    assert main(["data", "import-lerobot", str(foreign), "--out", str(tmp_path / "nope"), "--intent-map", str(intent_map)]) == 2
    assert not (tmp_path / "nope").exists()  # no joint names and no --joint-columns
    assert (
        main(
            [
                "data",
                "import-lerobot",
                str(foreign),
                "--out",
                str(tmp_path / "back"),
                "--intent-map",
                str(intent_map),
                "--joint-columns",
                "0:7",
            ]
        )
        == 0
    )
    back = read_episodes(tmp_path / "back")
    for before, after in zip(source, back, strict=True):
        assert after.source == "lerobot-import" and after.intent == before.intent and after.seed is None
        q = before.joint_positions.astype(np.float32).astype(np.float64)
        assert np.array_equal(after.joint_positions, q)
        # TCP poses by the analytic kinematics (Franka's DH parameters) agree with MuJoCo's TCP site to under a millimetre.
        assert np.max(np.abs(after.ee_position - before.ee_position)) < 1e-3
        # joint-delta is q_{t+1} - q_t of the imported joints on every row but the last, which is zero:
        # a correction's recorder kept its real last motion from a state it did not store.
        assert np.array_equal(after.actions_joint_delta[:-1], np.diff(q, axis=0)) and not after.actions_joint_delta[-1].any()
        assert np.allclose(after.actions_joint_delta[:-1], before.actions_joint_delta[:-1], atol=1e-6)
        # ee-delta from those poses: within 1 mm and 3 mrad of the simulator's on every row (measured: 0.42 mm, 1.6 mrad).
        assert np.abs(after.actions_ee_delta[:-1, :3] - before.actions_ee_delta[:-1, :3]).max() < 1e-3
        assert np.abs(after.actions_ee_delta[:-1, 3:] - before.actions_ee_delta[:-1, 3:]).max() < 3e-3
        assert after.metadata["gripper_command"].startswith("not recorded") and not after.gripper_command.any()
        if before.intent not in TASK_IDS:  # the interjection is the correction's utterance, not an extra event
            assert [u.text for u in after.utterances] == [before.utterances[0].text] and "language_events" not in after.metadata


def test_video_export_renders_every_frame_at_its_timestamp(dataset: Path, tmp_path: Path) -> None:
    small = tmp_path / "small"
    episodes = read_episodes(dataset)
    with EpisodeWriter(small, TRACKED_OBJECTS) as writer:
        for episode in (episodes[1], episodes[2]):
            writer.write(episode)
    out = tmp_path / "lerobot"
    assert main(["data", "export", str(small), "--format", "lerobot", "--out", str(out), "--video", "--cameras", "front"]) == 0
    info = json.loads((out / "meta/info.json").read_text())
    feature = info["features"]["observation.images.front"]
    assert feature["dtype"] == "video" and feature["shape"] == [240, 320, 3] and feature["info"]["video.fps"] == 10
    video = out / "videos/observation.images.front/chunk-000/file-000.mp4"
    with av.open(str(video)) as container:
        times = [round(float(frame.time), 3) for frame in container.decode(video=0)]
    total = episodes[1].num_steps + episodes[2].num_steps
    assert times == [round(i / 10, 3) for i in range(total)]
    meta = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert meta[1]["videos/observation.images.front/from_timestamp"] == pytest.approx(episodes[1].num_steps / 10)
    assert meta[1]["videos/observation.images.front/to_timestamp"] == pytest.approx(total / 10)
    stats = json.loads((out / "meta/stats.json").read_text())["observation.images.front"]
    assert np.asarray(stats["mean"]).shape == (3, 1, 1) and 0.0 <= np.min(stats["min"]) <= np.max(stats["max"]) <= 1.0


def test_bad_datasets_get_one_sentence_and_leave_nothing(dataset: Path, exported: Path, tmp_path: Path, capsys) -> None:
    old = tmp_path / "old"
    shutil.copytree(exported, old)
    info = json.loads((old / "meta/info.json").read_text())
    (old / "meta/info.json").write_text(json.dumps(info | {"codebase_version": "v2.1"}))
    unknown = tmp_path / "unknown"
    shutil.copytree(exported, unknown)
    meta = pq.read_table(unknown / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(meta.drop_columns(["lilac/intent", "lilac/utterance_intents"]), unknown / "meta/episodes/chunk-000/file-000.parquet")
    cases = [
        (["data", "import-lerobot", str(tmp_path / "missing")], "is not a folder"),
        (["data", "import-lerobot", str(dataset)], "meta/info.json is missing"),
        (["data", "import-lerobot", str(old)], "convert it with LeRobot's convert_dataset_v21_to_v30"),
        (["data", "import-lerobot", str(unknown)], "names no lilac intent; pass --intent ID or --intent-map"),
        (["data", "import-lerobot", str(exported), "--joint-columns", "0:6"], "a Franka has 7 joints"),
        (["data", "export", str(dataset), "--format", "lerobot", "--video", "--cameras", "side"], "unknown camera 'side'"),
        (["data", "export", str(tmp_path / "missing"), "--format", "lerobot"], "has no dataset.json"),
    ]
    for arguments, message in cases:
        out = tmp_path / "out"
        assert main([*arguments, "--out", str(out)]) == 2, arguments
        assert message in capsys.readouterr().err, arguments
        assert not out.exists()
    assert main(["data", "export", str(dataset), "--format", "lerobot", "--out", str(exported)]) == 2
    assert "already exists" in capsys.readouterr().err
