"""Bad command-line arguments, generated with hypothesis (issue 11): every command refuses them with
exit code 2 and one line, never a traceback, and leaves every file as it was (not even the missing
parent folder of its output is created). Then the specific
cases of the issue: replacing what lilac-robot did not write, outputs inside inputs, unbounded
counts, worker caps, outputs lilac-robot cannot create, and misleading messages."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lilac_robot.cli import main
from lilac_robot.cli._common import parse_tasks, require_intent
from lilac_robot.cli._harness import _choices
from lilac_robot.methods import METHODS
from lilac_robot.evaluation.plan import EVALUATION_CONDITIONS
from lilac_robot.data.dataset import EpisodeWriter, read_episodes
from lilac_robot.data.generation_plan import GenerationPlan, plan_jobs
from lilac_robot.errors import UserInputError
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.world.objects import TRACKED_OBJECTS
from test_lila_import import _write_mini_lila

pytestmark = pytest.mark.xdist_group("faults")  # shares the synthetic run with test_faults_files

settings.register_profile(
    "faults",
    derandomize=True,
    deadline=None,
    max_examples=120,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


# -- what hypothesis draws ------------------------------------------------------------------------
PATHS = ("empty", "nul", "a-file", "under-a-file", "dangling", "existing-dir", "proc", "missing")
ONE_BANANA_DEMO = ("--tasks", "pick-banana", "--demos-per-task", "1", "--corrections-per-intent", "0", "--utterances-per-episode", "1")
"""`lilac data generate` options for the smallest dataset: one pick-banana demonstration, no corrections."""
OUT_PATHS = PATHS[:-1]


def _refused_by(check: Callable[[str], object]) -> Callable[[str], bool]:
    """A filter keeping the strings that the command's own validator `check` refuses."""

    def refused(text: str) -> bool:
        try:
            check(text)
        except UserInputError:
            return True
        return False

    return refused


def _intents(text: str) -> None:
    for piece in text.split(","):
        if piece.strip():
            require_intent(piece.strip())


NOT_INTEGERS = st.sampled_from(["1e9", "ten", "", "0x10", "1.5"])


def _out_of(low: int, high: int) -> st.SearchStrategy[str]:
    return st.one_of(st.integers(max_value=low - 1).map(str), st.integers(min_value=high + 1).map(str), NOT_INTEGERS)


def _below(low: int) -> st.SearchStrategy[str]:
    return st.one_of(st.integers(max_value=low - 1).map(str), NOT_INTEGERS)


def _bad_float(allowed: str) -> st.SearchStrategy[str]:
    """Strings that are no number or a number outside `allowed` ("positive", "non-negative", "fraction")."""
    reals = st.floats(allow_nan=True, allow_infinity=True)
    if allowed == "positive":
        bad = reals.filter(lambda x: not 0 < x < float("inf"))
    elif allowed == "non-negative":
        bad = reals.filter(lambda x: not 0 <= x < float("inf"))
    else:
        bad = reals.filter(lambda x: not 0 <= x < 1)
    return st.one_of(bad.map(repr), st.sampled_from(["nan", "inf", "-inf", "one", ""]))


BAD_TASKS = st.text(max_size=30).filter(_refused_by(parse_tasks))
OPTIONS: dict[str, dict[str, st.SearchStrategy]] = {
    "generate": {
        "--demos-per-task": _out_of(1, 10_000),
        "--corrections-per-intent": _out_of(0, 20_000),
        "--utterances-per-episode": _out_of(1, 100),
        "--perturb": _bad_float("fraction"),
        "--seed": _out_of(0, 2**32 - 1),
        "--workers": _below(1),
        "--tasks": BAD_TASKS,
        "--out": st.sampled_from(OUT_PATHS),
    },
    "train": {
        "--epochs": _out_of(1, 100_000),
        "--batch-size": _out_of(1, 1_000_000),
        "--hidden-dim": _out_of(1, 4096),
        "--threads": _out_of(1, 256),
        "--learning-rate": _bad_float("positive"),
        "--weight-decay": _bad_float("non-negative"),
        "--dart-sigma": _bad_float("non-negative"),
        "--val-fraction": _bad_float("fraction"),
        "--seed": _out_of(0, 2**32 - 1),
        "--encoder": st.sampled_from(["", " ", "no-such-encoder", "a-file"]),
        "--out": st.sampled_from((*OUT_PATHS, "the-data", "inside-data")),
        "--data": st.sampled_from(PATHS),
    },
    "eval": {
        "--episodes": _out_of(1, 10_000),
        "--workers": _below(1),
        "--seed": _out_of(0, 2**32 - 1),
        "--methods": st.text(max_size=20).filter(_refused_by(lambda t: _choices(t, METHODS, "methods"))),
        "--tasks": BAD_TASKS,
        "--users": st.text(max_size=12).filter(lambda t: t not in ("oracle", "population")),
        "--condition": st.text(max_size=20).filter(_refused_by(lambda t: _choices(t, EVALUATION_CONDITIONS, "condition"))),
        "--out": st.sampled_from((*OUT_PATHS, "inside-run")),
        "--runs": st.sampled_from(("missing", "a-file", "the-data")),
    },
    "import-lila": {"DIR": st.sampled_from(PATHS), "--out": st.sampled_from((*OUT_PATHS, "inside-lila")), "--tasks": BAD_TASKS},
    "info": {"PATH": st.sampled_from(PATHS)},
    "plot": {
        "--out": st.sampled_from(("empty", "a-folder.png", "x.jpg", "under-a-file", "proc")),
        "--intents": st.text(max_size=20).filter(_refused_by(_intents)),
    },
    "parse": {"--run": st.sampled_from(("empty", "missing", "a-file", "the-data", "existing-dir"))},
}


@st.composite
def bad_command(draw: st.DrawFn) -> tuple[str, str, str]:
    command = draw(st.sampled_from(sorted(OPTIONS)))
    option = draw(st.sampled_from(sorted(OPTIONS[command])))
    return command, option, draw(OPTIONS[command][option])


# -- turning a draw into a command line ---------------------------------------------------------
def _path(token: str, scratch: Path, dataset: Path, run: Path, lila: Path) -> str:
    made = {
        "empty": "",
        "nul": str(scratch / "a\0b"),
        "a-file": str(scratch / "notes.txt"),
        "under-a-file": str(scratch / "notes.txt" / "out"),
        "dangling": str(scratch / "dangling"),
        "existing-dir": str(scratch / "mine"),
        "proc": "/proc/lilac-robot-test/out",
        "missing": str(scratch / "missing"),
        "the-data": str(dataset),
        "inside-data": str(dataset / "run"),
        "inside-run": str(run / "results"),
        "inside-lila": str(lila / "out"),
        "a-folder.png": str(scratch / "mine.png"),
        "x.jpg": str(scratch / "plot.jpg"),
    }
    return made.get(token, token)


def _argv(command: str, option: str, value: str, scratch: Path, dataset: Path, run: Path, lila: Path) -> list[str]:
    def path(token: str) -> str:
        return _path(token, scratch, dataset, run, lila)

    base: dict[str, list[str]] = {
        "generate": [
            "data",
            "generate",
            *ONE_BANANA_DEMO,
            "--perturb",
            "0",
            "--seed",
            "0",
            "--workers",
            "1",
            "--out",
            str(scratch / "nested" / "new"),
        ],
        "train": [
            "train",
            "--model",
            "lilac",
            "--data",
            str(dataset),
            "--out",
            str(scratch / "nested" / "new"),
            "--epochs",
            "1",
            "--batch-size",
            "64",
            "--hidden-dim",
            "8",
            "--threads",
            "1",
            "--learning-rate",
            "0.001",
            "--weight-decay",
            "0",
            "--dart-sigma",
            "0",
            "--val-fraction",
            "0.2",
            "--seed",
            "0",
            "--encoder",
            "all-MiniLM-L6-v2",
            "--quiet",
        ],
        "eval": [
            "eval",
            "--runs",
            str(run),
            "--methods",
            "lilac",
            "--tasks",
            "pick-banana",
            "--condition",
            "nominal",
            "--users",
            "oracle",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--seed",
            "0",
            "--out",
            str(scratch / "nested" / "new"),
        ],
        "import-lila": ["data", "import-lila", str(lila), "--out", str(scratch / "nested" / "new"), "--tasks", "all"],
        "info": ["data", "info", str(dataset)],
        "plot": ["data", "plot", str(dataset), "--out", str(scratch / "nested" / "new.png"), "--intents", "left"],
        "parse": ["parse", "--run", str(run), "go left"],
    }
    argv = base[command]
    is_path = option in ("--out", "--data", "--runs", "--run", "DIR", "PATH") or (option == "--encoder" and value == "a-file")
    value = path(value) if is_path else value
    if option in ("DIR", "PATH"):
        argv[2] = value
    else:
        argv[argv.index(option) + 1] = value
    return argv


def _tree(*roots: Path) -> dict[str, str]:
    found = {}
    for root in roots:
        for path in sorted(root.rglob("*")):
            key = str(path)
            if path.is_symlink():
                found[key] = f"-> {os.readlink(path)}"
            elif path.is_file():
                found[key] = hashlib.sha256(path.read_bytes()).hexdigest()
            else:
                found[key] = "dir"
    return found


def _exit_code(argv: list[str]) -> tuple[int, str]:
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse refuses unparsable values itself
            code = exit_.code if isinstance(exit_.code, int) else 1
    return code, stderr.getvalue()


@pytest.fixture(scope="module")
def lila(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("lila") / "lila"
    _write_mini_lila(root, demos_per_task=1)
    return root


@settings(settings.get_profile("faults"))
@given(case=bad_command())
def test_bad_arguments_exit_2_with_one_line_and_touch_nothing(
    case, synthetic_dataset: Path, synthetic_run: Path, lila: Path, tmp_path_factory: pytest.TempPathFactory
):
    scratch = tmp_path_factory.mktemp("case")
    (scratch / "notes.txt").write_text("mine")
    (scratch / "dangling").symlink_to(scratch / "nowhere" / "x")
    for folder in ("mine", "mine.png"):
        (scratch / folder).mkdir()
        (scratch / folder / "keep.txt").write_text("mine")
    argv = _argv(*case, scratch, synthetic_dataset, synthetic_run, lila)
    before = _tree(scratch, synthetic_dataset, synthetic_run, lila)
    code, stderr = _exit_code(argv)
    assert code == 2, (argv, stderr)
    assert "Traceback" not in stderr and stderr.strip(), (argv, stderr)
    assert _tree(scratch, synthetic_dataset, synthetic_run, lila) == before, argv


# -- the cases, one by one ------------------------------------------------------------------
def test_train_force_onto_a_dataset_exits_2_and_keeps_it(synthetic_dataset: Path, tmp_path: Path):
    data = tmp_path / "D"
    shutil.copytree(synthetic_dataset, data)
    (data / "NOTES.txt").write_text("my notes")
    before = _tree(data)
    code, stderr = _exit_code(["train", "--model", "lilac", "--data", str(data), "--out", str(data), "--epochs", "1", "--force", "--quiet"])
    assert code == 2 and "lies inside the input" in stderr
    other = tmp_path / "E"
    shutil.copytree(synthetic_dataset, other)
    code, stderr = _exit_code(
        ["train", "--model", "lilac", "--data", str(data), "--out", str(other), "--epochs", "1", "--force", "--quiet"]
    )
    assert code == 2 and "cannot be replaced" in stderr and "left untouched" in stderr
    assert _tree(data) == before and (other / "dataset.json").is_file()


def test_force_replaces_only_a_run_holding_nothing_else(synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run, run)
    (run / "eval").mkdir()
    (run / "eval" / "results.json").write_text("{}")
    code, stderr = _exit_code(
        ["train", "--model", "lilac", "--data", str(synthetic_dataset), "--out", str(run), "--epochs", "1", "--force", "--quiet"]
    )
    assert code == 2 and "'eval'" in stderr and (run / "eval" / "results.json").read_text() == "{}"
    shutil.rmtree(run / "eval")
    code, stderr = _exit_code(
        [
            "train",
            "--model",
            "lilac",
            "--data",
            str(synthetic_dataset),
            "--out",
            str(run),
            "--epochs",
            "1",
            "--hidden-dim",
            "8",
            "--force",
            "--quiet",
        ]
    )
    assert code == 0, stderr
    assert json.loads((run / "config.json").read_text())["model"]["hidden_dim"] == 8


def test_outputs_inside_inputs_and_the_working_folder_are_refused_before_any_work(
    synthetic_dataset: Path, synthetic_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    code, stderr = _exit_code(
        [
            "eval",
            "--runs",
            str(synthetic_run),
            "--methods",
            "lilac",
            "--tasks",
            "pick-banana",
            "--episodes",
            "1",
            "--condition",
            "nominal",
            "--out",
            str(synthetic_run / "eval"),
        ]
    )
    assert code == 2 and "lies inside the input" in stderr and not (synthetic_run / "eval").exists()
    code, stderr = _exit_code(
        ["train", "--model", "lilac", "--data", str(synthetic_dataset), "--out", str(synthetic_dataset / "runs" / "a")]
    )
    assert code == 2 and "lies inside the input" in stderr and not (synthetic_dataset / "runs").exists()
    work = tmp_path / "work"
    shutil.copytree(synthetic_run, work)
    monkeypatch.chdir(work)
    before = _tree(work)
    code, stderr = _exit_code(
        ["train", "--model", "lilac", "--data", str(synthetic_dataset), "--out", ".", "--epochs", "1", "--force", "--quiet"]
    )
    assert code == 2 and "folder you are working in" in stderr and _tree(work) == before


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lilac_robot.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_unbounded_counts_are_refused_at_once(synthetic_run: Path, tmp_path: Path):
    result = _cli("data", "generate", "--demos-per-task", "1000000000", "--out", str(tmp_path / "huge"), timeout=60)
    assert result.returncode == 2 and "--demos-per-task must be a whole number from 1 to 10000" in result.stderr
    result = _cli("eval", "--methods", "endeff", "--episodes", "1000000000", "--out", str(tmp_path / "results"), timeout=60)
    assert result.returncode == 2 and "--episodes must be from 1 to 10000" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_plan_is_built_lazily():
    jobs = plan_jobs(GenerationPlan(demos_per_task=10**9, corrections_per_intent=10**9))
    assert len(jobs) == 5 * 10**9
    last = jobs[-1]
    assert (last.task, last.demo_index) == ("pour-coffee", 10**9 - 1) and len(last.corrections) > 0


def _eager_deal(plan: GenerationPlan) -> list[tuple[str, int, tuple[str, ...]]]:
    """The deal as 0.1.0 built it, in full: every correction handed to the next eligible demonstration."""
    from lilac_robot.data.generation_plan import IN_BETWEEN_SOURCE_TASKS

    demos = [(task, d) for task in plan.tasks for d in range(plan.demos_per_task)]
    assigned: list[list[str]] = [[] for _ in demos]
    dealt = 0
    for intent in plan.correction_intents():
        sources = IN_BETWEEN_SOURCE_TASKS.get(intent, plan.tasks)
        eligible = sorted((i for i, (task, _) in enumerate(demos) if task in sources), key=lambda i: (demos[i][1], i))
        for _ in range(plan.corrections_per_intent):
            assigned[eligible[dealt % len(eligible)]].append(intent)
            dealt += 1
    return [(task, d, tuple(c)) for (task, d), c in zip(demos, assigned, strict=True)]


@pytest.mark.parametrize(
    "tasks",
    [
        ("pick-cereal",),
        ("pour-coffee", "pick-banana"),
        ("pour-cereal", "pour-coffee", "pick-cereal"),
        ("pick-banana", "pick-fruit-basket", "pick-cereal", "pour-cereal", "pour-coffee"),
    ],
)
def test_the_lazy_plan_deals_exactly_as_the_full_one(tasks: tuple[str, ...]):
    for demos in (1, 2, 3, 7):
        for corrections in (0, 1, 2, 5, 13, 41):
            plan = GenerationPlan(tasks=tasks, demos_per_task=demos, corrections_per_intent=corrections)
            assert [(j.task, j.demo_index, j.corrections) for j in plan_jobs(plan)] == _eager_deal(plan), (demos, corrections)


def test_more_workers_than_jobs_are_capped_with_a_note(tmp_path: Path):
    result = _cli("data", "generate", *ONE_BANANA_DEMO, "--workers", "64", "--out", str(tmp_path / "d"))
    assert result.returncode == 0, result.stderr
    assert "starting 1 worker(s), not 64" in result.stderr
    assert len(read_episodes(tmp_path / "d")) == 1


def test_outputs_lilac_robot_cannot_create_are_one_sentence(tmp_path: Path, lila: Path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    plan = ["--tasks", "pick-banana", "--demos-per-task", "1", "--corrections-per-intent", "0"]
    for out in (tmp_path / "file" / "data", Path("/proc/lilac-robot-test/data"), tmp_path / "dangling"):
        code, stderr = _exit_code(["data", "generate", *plan, "--out", str(out)])
        assert code == 2 and stderr.count("\n") == 1, (out, stderr)
    code, stderr = _exit_code(["data", "import-lila", str(lila), "--out", str(tmp_path / "dangling")])
    assert code == 2 and "symbolic link" in stderr
    assert not (tmp_path / "nowhere").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file"]


def test_a_plot_onto_a_folder_is_refused_before_drawing(synthetic_dataset: Path, tmp_path: Path):
    (tmp_path / "paths.png").mkdir()
    code, stderr = _exit_code(["data", "plot", str(synthetic_dataset), "--out", str(tmp_path / "paths.png")])
    assert code == 2 and "is a folder" in stderr and not list((tmp_path / "paths.png").iterdir())


def test_train_with_an_empty_encoder_or_a_diverging_learning_rate_writes_no_run(synthetic_dataset: Path, tmp_path: Path):
    out = tmp_path / "run"
    code, stderr = _exit_code(["train", "--model", "lilac", "--data", str(synthetic_dataset), "--out", str(out), "--encoder", ""])
    assert code == 2 and "--encoder" in stderr
    code, stderr = _exit_code(["train", "--model", "lilac", "--data", str(synthetic_dataset), "--out", str(out), "--learning-rate", "inf"])
    assert code == 2 and "--learning-rate must be a finite positive number" in stderr
    code, stderr = _exit_code(
        [
            "train",
            "--model",
            "lilac",
            "--data",
            str(synthetic_dataset),
            "--out",
            str(out),
            "--learning-rate",
            "1e30",
            "--epochs",
            "3",
            "--hidden-dim",
            "8",
            "--quiet",
        ]
    )
    assert code == 2 and "training diverged" in stderr and "no run was written" in stderr
    assert list(tmp_path.iterdir()) == []


def test_an_empty_out_is_not_reported_as_the_current_folder(tmp_path: Path):
    code, stderr = _exit_code(["data", "generate", "--out", ""])
    assert code == 2 and "the path is empty" in stderr and "already exists" not in stderr


def test_a_folder_a_starting_writer_left_is_not_called_foreign(tmp_path: Path):
    # What the winner of two concurrent writers has made before its manifest exists: a lock and an empty episodes/.
    (tmp_path / "d" / "episodes").mkdir(parents=True)
    (tmp_path / "d" / ".lock").touch()
    with EpisodeWriter(tmp_path / "d", TRACKED_OBJECTS) as writer:
        writer.write(synthetic_episodes(seed=0, per_task=1, per_correction=0, steps=5)[0])
    assert len(read_episodes(tmp_path / "d")) == 1


def test_the_loser_of_two_concurrent_generates_is_told_the_folder_is_taken(tmp_path: Path):
    out = tmp_path / "d"
    args = [sys.executable, "-m", "lilac_robot.cli", "data", "generate", *ONE_BANANA_DEMO, "--workers", "1", "--out", str(out)]
    first, second = (subprocess.Popen(args, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True) for _ in range(2))
    results = [(p.wait(timeout=120), p.communicate()[1]) for p in (first, second)]
    assert sorted(code for code, _ in results) == [0, 2], results
    loser = next(stderr for code, stderr in results if code == 2)
    assert "already exists" in loser or "another process" in loser, loser
    assert "not a lilac-robot dataset" not in loser
    assert len(read_episodes(out)) == 1
