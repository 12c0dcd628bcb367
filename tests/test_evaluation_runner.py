"""End-to-end episodes: simulated user -> real session loop -> controller -> SafetyFilter -> SimRobot.

Everything here is the real system (MuJoCo physics, the scripted expert as the user's plan, the
task's physical success check). The end-effector baseline needs no trained model, so it is the
method these tests drive; model-based methods are covered by tests/test_demo.py.
"""

import json

import pytest

from lilac_robot.cli import main
from lilac_robot.evaluation.harness import EvaluationConfig, run_evaluation
from lilac_robot.evaluation.plan import EpisodeSpec, plan_episodes
from lilac_robot.evaluation.runner import EpisodeRunner
from lilac_robot.users.vocabulary import load_vocabulary


@pytest.fixture(scope="module")
def runner():
    return EpisodeRunner({}, load_vocabulary())


def test_endeff_oracle_solves_pick_banana_through_the_session_loop(runner):
    record = runner.run(EpisodeSpec("endeff", "pick-banana", "nominal", "oracle", 0, 0))
    assert record.success and record.failure_cause is None
    assert record.mode_switches > 3  # [x, y] alone cannot descend or turn
    assert record.corrections == 0 and not record.correction_active.any()
    assert record.ee_path_base.shape == (int(round(record.time_s * 10)) + 1, 3)
    assert record.path_length_m > 0.3 and record.input_jerk > 0
    texts = [text for _, text in record.events]
    assert "closed the gripper" in texts and "opened the gripper" in texts


def test_population_episode_is_repeatable_and_paired_across_methods(runner):
    spec = EpisodeSpec("endeff", "pick-banana", "shifted", "population", 1, 1)
    first, second = runner.run(spec).to_json(), runner.run(spec).to_json()
    assert first == second
    assert first["user"] == "user-2"
    other_method = EpisodeSpec("lilac", "pick-banana", "shifted", "population", 1, 1)
    assert other_method.user_seed == spec.user_seed  # same user noise for every method


def test_plan_orders_and_seeds_the_grid():
    specs = plan_episodes(("lilac", "endeff"), ("pick-banana",), ("nominal", "ambiguous"), "oracle", 3, base_seed=10)
    assert len(specs) == 12
    assert [s.seed for s in specs[:3]] == [10, 11, 12]
    assert specs[0].world_condition == "nominal" and specs[-1].condition == "ambiguous" and specs[-1].world_condition == "nominal"


def test_harness_output_does_not_depend_on_worker_count(tmp_path):
    results = {}
    for workers in (1, 2):
        config = EvaluationConfig(
            methods=("endeff",), tasks=("pick-banana",), conditions=("nominal",), users="oracle", episodes=2, run_dirs={}, workers=workers
        )  # 2 episodes: 2 workers really start
        out = tmp_path / f"workers{workers}"
        results[workers] = run_evaluation(config, out, progress=False)
        assert sorted(p.name for p in out.iterdir()) == [
            ".lilac-robot-output.json",
            "bars_nominal.png",
            "episodes.jsonl",
            "report.md",
            "results.json",
            "trajectories_nominal.png",
        ]
    one, two = results[1], results[2]
    assert one["methods"]["endeff"]["success_rate"] == 1.0
    for key in ("success_rate", "input_jerk", "mode_switches", "path_length_m", "time_s"):
        assert one["methods"]["endeff"][key] == two["methods"]["endeff"][key]
    assert json.loads((tmp_path / "workers1" / "results.json").read_text())["settings"]["episodes_run"] == 2
    assert (tmp_path / "workers1" / "episodes.jsonl").read_bytes() == (tmp_path / "workers2" / "episodes.jsonl").read_bytes()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--methods", "lilac,teleport"], "unknown value 'teleport'"),
        (["--methods", "lilac"], "no run among --runs holds a lilac model"),
        (["--users", "crowd"], "--users must be one of"),
        (["--episodes", "0"], "--episodes must be from 1 to"),
        (["--tasks", "juggle"], "unknown task id"),
    ],
)
def test_bad_harness_arguments_exit_2_before_writing(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    assert main(["eval", "--out", str(out), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_existing_output_and_ambiguous_without_vocabulary_exit_2(tmp_path, capsys):
    (tmp_path / "taken").mkdir()
    assert main(["eval", "--methods", "endeff", "--out", str(tmp_path / "taken")]) == 2
    assert "already exists" in capsys.readouterr().err
    vocab = json.loads(load_vocabulary.__globals__["DEFAULT_VOCABULARY_PATH"].read_text())
    vocab.pop("ambiguous")
    (tmp_path / "vocab.json").write_text(json.dumps(vocab))
    args = [
        "eval",
        "--methods",
        "endeff",
        "--condition",
        "ambiguous",
        "--vocab",
        str(tmp_path / "vocab.json"),
        "--out",
        str(tmp_path / "o"),
    ]
    assert main(args) == 2
    assert "no 'ambiguous' utterances" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
