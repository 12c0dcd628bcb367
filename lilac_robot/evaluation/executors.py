# Exercised by tests/test_evaluation_runner.py, tests/test_ray_executor.py
"""Where evaluation episodes run: the local process pool (`harness`) or a Ray cluster.

    local   `workers` spawned processes on this machine (the default; `harness.run_episodes`)
    ray     one Ray actor per worker, on any node of a Ray cluster (`run_on_ray`)

Both run every `EpisodeSpec` in a fresh process that loads the models once and is configured the
same way (one BLAS/OpenMP/torch thread), and both return the records in plan order, so the same
plan gives a byte-identical `episodes.jsonl` with either executor and any number of workers.

Ray: without an address this process joins the Ray instance it already runs (`ray.init` called
before, e.g. by a test) or else starts a private local one with `workers` CPUs and stops it
afterwards. With `address` ("HOST:PORT" of a head node, or "auto") it connects to that cluster
and only disconnects afterwards. Nodes need the same lilac-robot installed, nothing else: the run
folders and the vocabulary travel to the actors through Ray's object store (`pack_directory`), so
the nodes need no shared file system. `workers` = 0 means one actor per CPU of the cluster.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import EpisodeSpec

EXECUTORS: Final[tuple[str, ...]] = ("local", "ray")
CONNECT_TIMEOUT_S: Final[float] = 5.0

PackedDirectory = dict[str, bytes]


def pack_directory(directory: Path) -> PackedDirectory:
    """{relative path: bytes} of every regular file under `directory` (hidden files excluded)."""
    directory = Path(directory)
    return {
        str(path.relative_to(directory)): path.read_bytes()
        for path in sorted(directory.rglob("*"))
        if path.is_file() and not any(part.startswith(".") for part in path.relative_to(directory).parts)
    }


def unpack_directory(packed: PackedDirectory, directory: Path) -> Path:
    """Write a `pack_directory` result under `directory` (created); returns `directory`."""
    for relative, payload in packed.items():
        target = Path(directory) / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(payload)
    return Path(directory)


class _EpisodeActor:
    """A Ray actor: one process holding one `EpisodeRunner`, set up as a pool worker is."""

    def __init__(self, runs: Mapping[str, PackedDirectory], vocabulary: bytes | None) -> None:
        # The pool's own initialiser, so both executors build runners the same way.
        from lilac_robot.evaluation.harness import _initialise_worker

        self._folder = tempfile.TemporaryDirectory(prefix="lilac-ray-actor-")
        root = Path(self._folder.name)
        run_dirs = {method: unpack_directory(files, root / "runs" / method) for method, files in runs.items()}
        vocabulary_path = None
        if vocabulary is not None:
            vocabulary_path = root / "vocabulary.json"
            vocabulary_path.write_bytes(vocabulary)
        _initialise_worker(run_dirs, vocabulary_path)

    def run(self, indexed_spec: tuple[int, EpisodeSpec]) -> tuple[int, dict]:
        from lilac_robot.evaluation.harness import _run_in_worker

        return _run_in_worker(indexed_spec)


def require_ray() -> Any:
    """The `ray` module, or `UserInputError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserInputError(
            "--executor ray needs Ray: install it with pip install -e '.[ray]' (or pip install 'lilac-robot[ray]')"
        ) from None
    return ray


def require_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """`UserInputError` unless something accepts TCP connections at `address` ("[ray://]HOST:PORT").

    Checked before `ray.init`, which would otherwise retry an unreachable head for minutes.
    """
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise UserInputError(f"--address {address!r} is not HOST:PORT (or 'auto'); give the head node's address, e.g. 10.0.0.5:6379")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise UserInputError(
            f"nothing answers at --address {address} ({error.strerror or error}); start the head with "
            f"ray start --head --port {port}, or check the address"
        ) from None


@contextlib.contextmanager
def ray_session(address: str | None, workers: int) -> Iterator[Any]:
    """The `ray` module connected as the module docstring says; disconnects (or stops) on exit."""
    ray = require_ray()
    if ray.is_initialized() and address is None:
        yield ray
        return
    if ray.is_initialized():
        raise UserInputError(f"this process is already connected to a Ray cluster; cannot also connect to {address}")
    if address is not None and address != "auto":
        require_reachable(address)
    try:
        if address is None:
            ray.init(
                address="local",
                num_cpus=workers if workers > 0 else (os.cpu_count() or 1),
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=False,
            )
        else:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as error:
        raise UserInputError(
            f"cannot connect to the Ray cluster at {address} ({error}); start it with ray start --head, or check --address"
        ) from None
    try:
        yield ray
    finally:
        ray.shutdown()


def run_on_ray(
    specs: Sequence[EpisodeSpec],
    run_dirs: Mapping[str, Path],
    vocabulary_path: Path | None,
    workers: int,
    address: str | None,
    on_record: Callable[[int, dict], None],
) -> None:
    """Run every spec on Ray actors, calling `on_record(plan index, record JSON)` as each finishes.

    Each actor takes one episode at a time and gets the next as soon as it returns, so a slow
    episode never holds the others back. KeyboardInterrupt kills the actors and propagates.
    """
    from lilac_robot.processes import THREAD_VARIABLES

    with ray_session(address, workers) as ray:
        actor_class = ray.remote(num_cpus=1, runtime_env={"env_vars": {name: "1" for name in THREAD_VARIABLES}})(_EpisodeActor)
        count = workers if workers > 0 else max(1, int(ray.cluster_resources().get("CPU", 1)))
        count = min(count, len(specs))
        runs = ray.put({method: pack_directory(path) for method, path in run_dirs.items()})
        vocabulary = Path(vocabulary_path).read_bytes() if vocabulary_path is not None else None
        actors = [actor_class.remote(runs, vocabulary) for _ in range(count)]
        try:
            pending = iter(enumerate(specs))
            in_flight = {actor.run.remote(work): actor for actor, work in zip(actors, pending)}
            while in_flight:
                [done], _ = ray.wait(list(in_flight), num_returns=1)
                actor = in_flight.pop(done)
                index, record = ray.get(done)
                on_record(index, record)
                work = next(pending, None)
                if work is not None:
                    in_flight[actor.run.remote(work)] = actor
        finally:
            for actor in actors:
                ray.kill(actor)
