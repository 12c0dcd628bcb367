"""Corrupt-file matrices (issue 11, items 6 and 7): damaged episode files, runs and LILA pickles are
refused in one sentence naming the file and the field, exit code 2, nothing written; real files,
the real loaders and the real CLI (in process) throughout."""

from __future__ import annotations

import json
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy._core import multiarray
from safetensors.numpy import load_file as load_numpy, save_file as save_numpy
from safetensors.torch import load_file, save_file

from lilac_robot.cli import main
from lilac_robot.data.dataset import episode_files, read_episodes
from lilac_robot.data.lila import SPLIT_FOLDERS, read_lila
from lilac_robot.errors import UserInputError
from lilac_robot.models.runs import load_run
from lilac_robot.models.runtime import ImitationRuntime
from test_lila_import import _write_mini_lila

pytestmark = pytest.mark.xdist_group("faults")  # one worker builds the shared dataset and run once


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


@pytest.fixture()
def dataset(synthetic_dataset: Path) -> Path:
    return synthetic_dataset


@pytest.fixture()
def run(synthetic_run: Path) -> Path:
    return synthetic_run


# -- episode files -------------------------------------------------------------------------------


def _replace(key: str, data: np.ndarray) -> Callable[[h5py.File], None]:
    def edit(handle: h5py.File) -> None:
        del handle[key]
        handle[key] = data

    return edit


def _set(key: str, index: tuple[int, ...], value: float) -> Callable[[h5py.File], None]:
    def edit(handle: h5py.File) -> None:
        handle[key][index] = value

    return edit


def _attr(name: str, value: object) -> Callable[[h5py.File], None]:
    def edit(handle: h5py.File) -> None:
        handle.attrs[name] = value

    return edit


def _zero_steps(handle: h5py.File) -> None:
    for key in (
        "obs/joint_positions",
        "obs/ee_position_base",
        "obs/ee_quat_base",
        "obs/gripper_width",
        "obs/object_positions_base",
        "actions/ee_delta",
        "actions/joint_delta",
        "actions/gripper_command",
    ):
        shape = (0, *handle[key].shape[1:])
        del handle[key]
        handle.create_dataset(key, shape=shape, dtype="f8")


def _external_link(handle: h5py.File) -> None:
    other = Path(handle.filename).with_name("other.h5")
    with h5py.File(other, "w") as elsewhere:
        elsewhere["q"] = handle["obs/joint_positions"][()]
    del handle["obs/joint_positions"]
    handle["obs/joint_positions"] = h5py.ExternalLink(str(other), "/q")


def _external_group(handle: h5py.File) -> None:
    other = Path(handle.filename).with_name("other.h5")
    with h5py.File(other, "w") as elsewhere:
        handle.copy("obs", elsewhere)
    del handle["obs"]
    handle["obs"] = h5py.ExternalLink(str(other), "/obs")


def _soft_link(handle: h5py.File) -> None:
    del handle["obs/joint_positions"]
    handle["obs/joint_positions"] = h5py.SoftLink("/actions/joint_delta")


def _huge_declared_shape(handle: h5py.File) -> None:
    del handle["actions/joint_delta"]
    handle.create_dataset("actions/joint_delta", shape=(10**9, 7), chunks=(1024, 7), compression="gzip", dtype="f8")


EPISODE_CORRUPTIONS: dict[str, tuple[Callable[[h5py.File], None], str]] = {
    "actions 1e300": (_set("actions/ee_delta", (0, 0), 1e300), "actions_ee_delta"),
    "gripper 7.0": (_set("actions/gripper_command", (1,), 7.0), "gripper_command"),
    "gripper width -1": (_set("obs/gripper_width", (1,), -1.0), "gripper_width"),
    "NaN position": (_set("obs/ee_position_base", (2, 1), np.nan), "ee_position"),
    "zero steps": (_zero_steps, "0 steps"),
    "control rate inf": (_attr("control_rate_hz", np.inf), "control rate"),
    "control rate complex": (_attr("control_rate_hz", np.complex128(10 + 1j)), "control_rate_hz"),
    "complex joint positions": (
        lambda h: _replace("obs/joint_positions", h["obs/joint_positions"][()].astype(complex))(h),
        "obs/joint_positions",
    ),
    "string positions": (_replace("obs/ee_position_base", np.array([b"a", b"b"])), "obs/ee_position_base"),
    "0-d actions": (_replace("actions/joint_delta", np.array(1.0)), "actions/joint_delta"),
    "string alphas": (_replace("language/alpha", np.array([b"x"])), "language/alpha"),
    "metadata a JSON list": (_attr("metadata", "[1, 2, 3]"), "metadata"),
    "intent an array": (_attr("intent", np.array([1.0, 2.0])), "intent"),
    "object names a string": (_attr("object_names", '"banana"'), "object_names"),
    "external link": (_external_link, "obs/joint_positions"),
    "external group": (_external_group, "obs/joint_positions"),
    "soft link": (_soft_link, "obs/joint_positions"),
    "huge declared shape": (_huge_declared_shape, "actions/joint_delta"),
}


@pytest.mark.parametrize("case", sorted(EPISODE_CORRUPTIONS))
def test_a_corrupt_episode_is_refused_on_read_naming_the_file(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str):
    edit, field = EPISODE_CORRUPTIONS[case]
    broken = tmp_path / "data"
    shutil.copytree(dataset, broken)
    victim = episode_files(broken)[1]
    with h5py.File(victim, "r+") as handle:
        edit(handle)
    with pytest.raises(UserInputError) as refused:
        read_episodes(broken)
    message = str(refused.value)
    assert str(victim) in message and field in message, message
    code, err = _cli(capsys, "data", "info", "--json", str(broken))
    assert code == 2 and str(victim) in err and len(err.strip().splitlines()) == 1
    code, err = _cli(capsys, "train", "--model", "lilac", "--data", str(broken), "--out", str(tmp_path / "run"), "--epochs", "1", "--quiet")
    assert code == 2 and str(victim) in err and not (tmp_path / "run").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


def test_data_info_prints_strict_json(dataset: Path, capsys: pytest.CaptureFixture[str]):
    def refuse(constant: str) -> None:
        raise AssertionError(f"data info printed {constant}")

    assert main(["data", "info", "--json", str(dataset)]) == 0
    summary = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert summary["complete"] is True and summary["episodes"] == len(episode_files(dataset))


def test_a_garbage_or_truncated_episode_file_is_one_sentence(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    broken = tmp_path / "data"
    shutil.copytree(dataset, broken)
    files = episode_files(broken)
    files[0].write_bytes(files[0].read_bytes()[: files[0].stat().st_size // 2])
    files[1].write_bytes(np.random.default_rng(0).bytes(4096))
    for victim in files[:2]:
        with pytest.raises(UserInputError, match="corrupt or truncated"):
            read_episodes(victim)
    code, err = _cli(capsys, "data", "info", str(broken))
    assert code == 2 and str(files[0]) in err


# -- runs ----------------------------------------------------------------------------------------


def _edit_weights(name: str, value: float) -> Callable[[Path], None]:
    def edit(run_dir: Path) -> None:
        state = load_file(str(run_dir / "weights.safetensors"))
        state[name][0] = value
        save_file(state, str(run_dir / "weights.safetensors"))

    return edit


def _edit_json(file: str, change: Callable[[dict], None]) -> Callable[[Path], None]:
    def edit(run_dir: Path) -> None:
        value = json.loads((run_dir / file).read_text())
        change(value)
        (run_dir / file).write_text(json.dumps(value))  # json.dumps writes NaN and Infinity as bare tokens

    return edit


def _edit_gate(run_dir: Path) -> None:
    tensors = load_numpy(str(run_dir / "gate_learned.safetensors"))
    tensors["weights"][3, 1] = np.nan
    save_numpy(tensors, str(run_dir / "gate_learned.safetensors"))


def _nan_embedding(run_dir: Path) -> None:
    embeddings = np.load(run_dir / "exemplar_embeddings.npy")
    embeddings[0, 0] = np.nan
    np.save(run_dir / "exemplar_embeddings.npy", embeddings)


def _set_item(key: str, index: int, value: float) -> Callable[[dict], None]:
    def change(value_dict: dict) -> None:
        value_dict[key][index] = value

    return change


RUN_CORRUPTIONS: dict[str, tuple[Callable[[Path], None], str]] = {
    "NaN weight": (_edit_weights("basis_head.0.weight", np.nan), "basis_head.0.weight"),
    "inf weight": (_edit_weights("context.no_context", np.inf), "context.no_context"),
    "NaN action_scale": (_edit_json("normalization.json", _set_item("action_scale", 0, np.nan)), "action_scale"),
    "action_scale 1e6": (_edit_json("normalization.json", _set_item("action_scale", 1, 1e6)), "action_scale"),
    "zero state_std": (_edit_json("normalization.json", _set_item("state_std", 2, 0.0)), "state_std"),
    "NaN gate weights": (_edit_gate, "gate_learned.safetensors"),
    "garbage gate file": (lambda r: (r / "gate_learned.safetensors").write_bytes(b"\x00garbage" * 50), "gate_learned.safetensors"),
    "threshold -1": (_edit_json("exemplars.json", lambda v: v.update(threshold=-1.0)), "threshold"),
    "NaN embedding": (_nan_embedding, "exemplar_embeddings.npy"),
    "killed in training": (_edit_json("metrics.json", lambda v: v.update(status="training")), "status 'training'"),
    "no metrics": (lambda r: (r / "metrics.json").unlink(), "metrics.json"),
    "control rate NaN": (_edit_json("config.json", lambda v: v.update(control_rate_hz=float("nan"))), "control_rate_hz"),
    "absurd hidden size": (_edit_json("config.json", lambda v: v["model"].update(hidden_dim=10**9)), "hidden_dim"),
    "unknown model kind": (_edit_json("config.json", lambda v: v["model"].update(kind="transformer")), "unknown model kind 'transformer'"),
}


@pytest.mark.parametrize("case", sorted(RUN_CORRUPTIONS))
def test_a_damaged_run_is_refused_on_load_naming_the_file_and_field(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
):
    edit, field = RUN_CORRUPTIONS[case]
    broken = tmp_path / "run"
    shutil.copytree(run, broken)
    edit(broken)
    with pytest.raises(UserInputError) as refused:
        load_run(broken)
    assert field in str(refused.value) and str(broken) in str(refused.value), str(refused.value)
    code, err = _cli(capsys, "parse", "--run", str(broken), "go left")
    assert code == 2 and field in err
    code, err = _cli(
        capsys,
        "eval",
        "--runs",
        str(broken),
        "--methods",
        "lilac",
        "--tasks",
        "pick-banana",
        "--episodes",
        "1",
        "--condition",
        "nominal",
        "--out",
        str(tmp_path / "results"),
    )
    assert code == 2 and field in err and not (tmp_path / "results").exists()


def test_an_unknown_model_kind_is_not_blamed_on_the_callers_kinds(run: Path, tmp_path: Path):
    broken = tmp_path / "run"
    shutil.copytree(run, broken)
    RUN_CORRUPTIONS["unknown model kind"][0](broken)
    with pytest.raises(UserInputError) as refused:
        ImitationRuntime.load(broken)
    assert "unknown model kind 'transformer'" in str(refused.value) and "needs one of" not in str(refused.value)


# -- LILA pickles ---------------------------------------------------------------------------------


class _Reduce:
    """Pickles as `function(*arguments)` (and BUILD `state`), without ever calling it here."""

    def __init__(self, function: object, arguments: tuple, state: object = None) -> None:
        self.value = (function, arguments) if state is None else (function, arguments, state)

    def __reduce__(self):
        return self.value


_STATE = [0.1] * 21
# The second of the two demonstrations the mini release's language file describes is the hostile one.
PICKLE_CORRUPTIONS: dict[str, tuple[object, str]] = {
    "a dict step": ([_STATE, {"q": 1}, _STATE], "a dict"),
    "a string step": ([_STATE, "<GRIP>", "rm -rf /", _STATE], "unexpected string"),
    "huge integers": ([_STATE, [10**400] * 21], "a list of 21 items"),
    "a state of strings": ([_STATE, ["0.1"] * 21], "a list of 21 items"),
    "a step list memory bomb": ([_STATE] * 200_001, "200001 entries"),
    "an array allocated huge at once": ([_STATE, _Reduce(multiarray._reconstruct, (np.ndarray, (10**12,), b"b"))], "larger than"),
    "an array with a huge stated shape": (
        [_STATE, _Reduce(multiarray._reconstruct, (np.ndarray, (0,), b"b"), (1, (10**11,), np.dtype("f8"), False, b""))],
        "larger than",
    ),
    "an object array": (
        [_STATE, _Reduce(multiarray._reconstruct, (np.ndarray, (0,), b"b"), (1, (10**9,), np.dtype("O"), False, [1]))],
        "Python objects",
    ),
}


@pytest.mark.parametrize("case", sorted(PICKLE_CORRUPTIONS))
def test_a_hostile_lila_pickle_of_allowed_globals_is_refused_before_it_allocates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
):
    content, expected = PICKLE_CORRUPTIONS[case]
    lila = tmp_path / "lila"
    _write_mini_lila(lila)
    victim = lila / SPLIT_FOLDERS["lila"] / "pick-cereal.pkl"
    victim.write_bytes(pickle.dumps([[_STATE, _STATE], content], protocol=3))
    with pytest.raises(UserInputError) as refused:
        read_lila(lila)
    assert str(victim) in str(refused.value) and expected in str(refused.value), str(refused.value)
    code, err = _cli(capsys, "data", "import-lila", str(lila), "--out", str(tmp_path / "out"))
    assert code == 2 and str(victim) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lila"]


def test_a_lila_pickle_that_is_not_a_list_is_refused(tmp_path: Path):
    lila = tmp_path / "lila"
    _write_mini_lila(lila)
    (lila / SPLIT_FOLDERS["il"] / "pick-banana.pkl").write_bytes(pickle.dumps({"demo": [_STATE, _STATE]}))
    with pytest.raises(UserInputError, match="list of 1 to"):
        read_lila(lila)


def test_a_lila_language_file_of_wrong_shapes_is_refused(tmp_path: Path):
    lila = tmp_path / "lila"
    _write_mini_lila(lila)
    victim = lila / SPLIT_FOLDERS["il"] / "pour-coffee.jsonl"
    victim.write_text(json.dumps({"id": 0, "language": "pour the coffee"}) + "\n" + json.dumps({"id": 1, "language": ["fine"]}) + "\n")
    with pytest.raises(UserInputError, match="not a LILA language file"):
        read_lila(lila)


def test_resume_never_deletes_episodes_its_plan_did_not_write(dataset: Path, tmp_path: Path):
    from lilac_robot.data.generate import _manifest_fields, resume_dataset
    from lilac_robot.data.generation_plan import GenerationPlan

    partial = tmp_path / "data"
    shutil.copytree(dataset, partial)
    manifest = json.loads((partial / "dataset.json").read_text())
    (partial / "dataset.json").write_text(json.dumps({**manifest, **_manifest_fields(GenerationPlan(demos_per_task=1))}))
    before = sorted(p.name for p in episode_files(partial))
    with pytest.raises(UserInputError, match="its plan did not write"):
        resume_dataset(partial, progress=False)
    assert sorted(p.name for p in episode_files(partial)) == before
