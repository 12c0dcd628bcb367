"""`lilac eval --executor ray`: the same plan gives a byte-identical episodes.jsonl on the local
process pool, on a local Ray instance (`ray.init(num_cpus=2)`) and on a real two-node Ray cluster
(`ray start --head` plus `ray start --address`, both on loopback).

Real components throughout: Ray itself, MuJoCo, the real sentence encoder, a LILAC model trained
here on synthetic demonstrations (`models.synthetic`) and the end-effector baseline. Ray starts
slowly on two cores, so the module shares one Ray instance and one cluster; every Ray process the
module starts is stopped by process group in a finaliser.
"""

from __future__ import annotations

import os

# Ray resolves 127.0.0.1 to the machine's network address; these tests talk only to loopback.
# A driver (this process, the `lilac eval` it starts) stays on loopback with this variable, set
# before Ray is imported anywhere in this process. The nodes (`ray start`) refuse to form a
# multi-node cluster with it, so they run Ray's own `ray start` entry point with its
# localhost-to-network-address rewrite switched off instead (`RAY_START`).
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"

import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from lilac_robot.cli import main
from lilac_robot.evaluation.harness import EvaluationConfig, run_evaluation
from lilac_robot.models.synthetic import synthetic_episodes
from lilac_robot.models.training import TrainConfig, train

pytestmark = pytest.mark.xdist_group("ray")

RAY_START = (
    "import sys, ray._private.services as services; services.resolve_ip_for_localhost = lambda host: host; "
    "from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()"
)
PLAN = dict(methods=("endeff", "lilac"), tasks=("pick-banana",), conditions=("nominal",), users="oracle", episodes=5)  # 10 episodes


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _stop_group(process: subprocess.Popen) -> None:
    """Stop a `ray start --block` we started and every process it spawned (its own process group)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    # Ray's helpers may outlive the blocking command for a moment; the group is ours alone.
    for _ in range(50):
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    process.wait()


def _ray_start(*arguments: str, log: Path) -> subprocess.Popen:
    """`ray start --block ...` on 127.0.0.1 in a process group of its own (see `RAY_START`)."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"} | {"RAY_USAGE_STATS_ENABLED": "0"}
    with log.open("w") as out:
        return subprocess.Popen(
            [
                sys.executable,
                "-c",
                RAY_START,
                "start",
                "--block",
                "--disable-usage-stats",
                "--num-cpus",
                "1",
                "--node-ip-address",
                "127.0.0.1",
                *arguments,
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )


def _wait_for_nodes(address: str, count: int, timeout_s: float = 120.0) -> None:
    probe = "import ray, sys; ray.init(address=sys.argv[1], logging_level='ERROR'); print(sum(1 for n in ray.nodes() if n['Alive']))"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = subprocess.run([sys.executable, "-c", probe, address], capture_output=True, text=True, timeout=timeout_s)
        if result.returncode == 0 and result.stdout.strip().splitlines()[-1:] == [str(count)]:
            return
        time.sleep(2)
    raise AssertionError(f"the Ray cluster at {address} did not reach {count} nodes")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("runs")
    train(
        synthetic_episodes(seed=0, per_task=3, per_correction=2, steps=15),
        TrainConfig(model="lilac", epochs=3, hidden_dim=16),
        folder / "lilac",
        progress=False,
        tensorboard=False,
    )
    return folder


@pytest.fixture(scope="module")
def pool_episodes(runs: Path, tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("pool") / "eval"
    run_evaluation(EvaluationConfig(**PLAN, run_dirs={"lilac": runs / "lilac"}, workers=2), out, progress=False)
    return (out / "episodes.jsonl").read_bytes()


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def two_node_cluster(tmp_path_factory) -> Iterator[str]:
    logs = tmp_path_factory.mktemp("ray-logs")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    started = [
        _ray_start(
            "--head", "--port", str(port), "--include-dashboard=false", "--ray-client-server-port", str(_free_port()), log=logs / "head.log"
        )
    ]
    try:
        time.sleep(3)
        started.append(_ray_start("--address", address, log=logs / "worker.log"))
        _wait_for_nodes(address, 2)
        yield address
    finally:
        for process in reversed(started):
            _stop_group(process)


def test_local_ray_gives_the_pools_episodes_byte_for_byte(runs: Path, pool_episodes: bytes, local_ray: None, tmp_path: Path) -> None:
    out = tmp_path / "ray"
    results = run_evaluation(EvaluationConfig(**PLAN, run_dirs={"lilac": runs / "lilac"}, workers=2, executor="ray"), out, progress=False)
    assert results["settings"]["executor"] == "ray" and results["settings"]["episodes_run"] == 10
    assert (out / "episodes.jsonl").read_bytes() == pool_episodes
    assert len(pool_episodes.splitlines()) == 10


def test_two_node_cluster_gives_the_pools_episodes_byte_for_byte(
    runs: Path, pool_episodes: bytes, two_node_cluster: str, tmp_path: Path
) -> None:
    out = tmp_path / "cluster"
    command = [
        sys.executable,
        "-m",
        "lilac_robot.cli",
        "eval",
        "--runs",
        str(runs),
        "--methods",
        "endeff,lilac",
        "--tasks",
        "pick-banana",
        "--condition",
        "nominal",
        "--episodes",
        "5",
        "--executor",
        "ray",
        "--address",
        two_node_cluster,
        "--out",
        str(out),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (out / "episodes.jsonl").read_bytes() == pool_episodes


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--executor", "dask"], "--executor must be one of local, ray"),
        (["--address", "127.0.0.1:6379"], "pass it with --executor ray"),
        (["--executor", "ray", "--address", "no-port"], "is not HOST:PORT"),
        (["--executor", "ray", "--address", f"127.0.0.1:{_free_port()}"], "nothing answers at --address"),
    ],
)
def test_bad_executor_arguments_are_one_sentence_and_write_nothing(arguments: list[str], message: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / "never"
    code = main(
        [
            "eval",
            "--methods",
            "endeff",
            "--tasks",
            "pick-banana",
            "--episodes",
            "1",
            "--condition",
            "nominal",
            "--out",
            str(out),
            *arguments,
        ]
    )
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_sweep_on_ray_gives_the_pools_episodes(pool_episodes: bytes, local_ray: None, tmp_path: Path) -> None:
    from lilac_robot.sweeps.runner import SweepRunner
    from lilac_robot.sweeps.spec import parse_spec

    text = '[sweep]\ntasks = ["pick-banana"]\nepisodes = 5\n\n[grid]\nmethods = ["endeff"]\n'
    SweepRunner(parse_spec(text, tmp_path / "spec.toml"), text, tmp_path / "sweep", executor="ray", workers=2, log=lambda _: None).run()
    episodes = (tmp_path / "sweep" / "cells" / "endeff_nominal_oracle" / "eval" / "episodes.jsonl").read_bytes()
    # The pool's plan runs endeff first: its first five episodes are this cell's.
    assert episodes == b"".join(pool_episodes.splitlines(keepends=True)[:5])
