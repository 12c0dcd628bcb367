"""The LILA twin (layout `lila`: objects raised on stands, the rest parked) and `lilac data replay`.

Real components: MuJoCo, the safety filter's joint-velocity path, the scripted expert's generated
data, and the public LILA release (../shared/data/lila; the tests that need it skip, saying so,
when it is absent).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lilac_robot.data.lila import convert_lila, read_lila
from lilac_robot.data.lila_twin import demonstration_layout, twin_distribution
from lilac_robot.data.replay import replay_episode
from lilac_robot.models.features import episode_states, state_vector
from lilac_robot.robot.sim import SimRobot
from lilac_robot.world.layout import LILA_TWIN, PARKED_Z_M, PLACED_OBJECTS, Placement, sample_layout, twin_layout
from lilac_robot.world.scene import World
from lilac_robot.world.tasks import TASK_SPECS


def _lilac(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay") / "data"
    done = _lilac(
        "data",
        "generate",
        "--tasks",
        "pick-banana,pour-coffee",
        "--demos-per-task",
        "1",
        "--corrections-per-intent",
        "1",
        "--utterances-per-episode",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    return out


def test_replay_of_generated_data_succeeds_and_is_deterministic(generated: Path) -> None:
    first, second = (_lilac("data", "replay", str(generated), "--json") for _ in range(2))
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    summary = json.loads(first.stdout)
    assert summary["episodes"] == 2  # the task demonstrations; corrections have no task to replay
    assert summary["success_rate"] == 1.0
    assert set(summary["tasks"]) == {"pick-banana", "pour-coffee"}
    assert all(row["episodes"] == 1 and row["success_rate"] == 1.0 for row in summary["tasks"].values())


def test_the_twin_estimation_on_generated_data_finds_the_grasped_objects(generated: Path) -> None:
    done = _lilac("data", "twin", str(generated), "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["twin"] is None  # no LILA imports in it
    errors = report["estimate_errors"]
    assert set(errors) == {"pick-banana", "pour-coffee"}
    for task, carried in (("pick-banana", "banana"), ("pour-coffee", "cup")):
        row = errors[task][carried]
        assert row["demonstrations"] == 1 and row["horizontal_median_m"] < 0.005 and row["height_median_m"] < 0.015


def test_replay_of_a_folder_that_is_no_dataset_is_one_clear_error(tmp_path: Path) -> None:
    done = _lilac("data", "replay", str(tmp_path))
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and str(tmp_path) in done.stderr


def test_a_raised_object_rests_on_its_stand_and_uninvolved_ones_are_parked() -> None:
    layout = twin_layout("pick-banana", {"banana": Placement(0.45, 0.25, 0.3, 0.2), "basket": Placement(0.55, -0.05, 0.1)})
    world = World()
    world.reset_to_layout(layout)
    world.step(500)  # 1 s
    banana, _ = world.object_pose("banana")
    np.testing.assert_allclose(banana, [0.45, 0.25, 0.2], atol=0.003)
    basket, _ = world.object_pose("basket")
    assert abs(basket[2]) < 0.003  # on the table: no stand under it
    for name in ("pedestal", "cup", "mug", "tray"):
        assert world.object_pose(name)[0][2] < PARKED_Z_M + 0.05, f"{name} is not parked on the floor"
    world.reset(0)  # a nominal scene again: every stand parked, the banana on the table
    world.step(100)
    assert abs(world.object_pose("banana")[0][2]) < 0.003


@pytest.mark.parametrize("task", sorted(LILA_TWIN))
def test_lila_layouts_draw_within_the_spread_of_the_twin(task: str) -> None:
    layouts = [sample_layout(seed, "lila", task) for seed in range(20)]
    assert sample_layout(3, "lila", task) == layouts[3] and layouts[0] != layouts[1]
    for layout in layouts:
        assert layout.task == task and set(layout.placements) == set(PLACED_OBJECTS)
        for name, ((x, y, z, _), (spread_x, spread_y, _)) in LILA_TWIN[task].items():
            placement = layout.placements[name]
            assert abs(placement.x - x) <= spread_x + 1e-12 and abs(placement.y - y) <= spread_y + 1e-12 and placement.z == z
        assert all(layout.placements[name].z == PARKED_Z_M for name in PLACED_OBJECTS if name not in LILA_TWIN[task])
    with pytest.raises(ValueError, match="lila condition needs one of the tasks"):
        sample_layout(0, "lila")


@pytest.fixture(scope="module")
def lila_import(lila_dir: Path) -> list:
    return convert_lila(read_lila(lila_dir))


def test_the_twin_table_is_what_the_import_gives(lila_import: list) -> None:
    assert twin_distribution(lila_import) == LILA_TWIN


def test_a_demonstration_layout_places_its_task_objects_and_parks_the_rest(lila_import: list) -> None:
    for episode in lila_import[:: len(lila_import) // 10]:
        placements = demonstration_layout(episode).placements
        spec = TASK_SPECS[episode.intent]
        placed = {name for name, p in placements.items() if p.z >= 0.0}
        assert placed == set(LILA_TWIN[episode.intent]), (episode.intent, placed)
        assert (spec.carried if spec.carried != "bowl" else "pedestal") in placed


def test_lila_pick_banana_demonstrations_with_consistent_markers_replay_and_unmarked_ones_never_close(lila_import: list) -> None:
    banana = [e for e in lila_import if e.intent == "pick-banana" and e.metadata["split"] == "lila"]
    consistent = [e for e in banana if e.metadata["gripper_markers"] == "consistent"][:4]
    results = [replay_episode(e) for e in consistent]
    assert sum(r.success for r in results) >= 3, results  # measured over the import: 21 of 24 such demonstrations
    unmarked = next(e for e in lila_import if e.intent == "pick-banana" and e.metadata["gripper_markers"] == "none")
    result = replay_episode(unmarked)
    assert not result.success and not result.gripper_closed and result.grasp_distance_m is None


def test_an_imported_state_is_the_state_the_twin_observes_in_its_layout(lila_import: list) -> None:
    """A model trained on the import meets the same object positions in the twin (parked objects too)."""
    world = World()
    for episode in lila_import[:: len(lila_import) // 10]:
        world.reset_to_layout(demonstration_layout(episode))
        world.place_arm(episode.joint_positions[0])
        observation = SimRobot(world, control_rate_hz=episode.control_rate_hz, task=episode.intent).observe()
        for i, name in enumerate(episode.object_names):
            np.testing.assert_allclose(episode.object_positions[0, i], observation.object_positions_base[name], atol=1e-9)
        recorded = episode_states(episode, state_features="tcp-log")[0]
        twin = state_vector(observation, episode.object_names, "tcp-log")
        np.testing.assert_allclose(recorded, twin, atol=0.05)  # the TCP by the DH model vs MuJoCo's site: < 1 mm apart


def test_the_carried_object_still_rides_with_the_tool_in_the_twin_frame(lila_import: list) -> None:
    episode = next(e for e in lila_import if e.intent == "pick-banana" and e.metadata["gripper_markers"] == "consistent")
    closed = np.flatnonzero(episode.gripper_command >= 0.5)
    grasp, release = int(closed[0]), int(closed[-1]) + 1
    banana = episode.object_positions[:, episode.object_names.index("banana")]
    np.testing.assert_allclose(
        banana[grasp:release] - banana[grasp], episode.ee_position[grasp:release] - episode.ee_position[grasp], atol=1e-12
    )
    np.testing.assert_allclose(banana[:grasp], np.broadcast_to(banana[0], (grasp, 3)))
    assert np.linalg.norm(episode.ee_position[release - 1] - episode.ee_position[grasp]) > 0.1  # it was carried somewhere
