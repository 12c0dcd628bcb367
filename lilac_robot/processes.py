# Exercised by tests/test_generate.py, tests/test_evaluation_runner.py
"""Work spread over spawned worker processes: the one pool generation, evaluation and aggregation use.

`worker_pool(K, initializer=f, initargs=a)` is a pool of K processes started with the "spawn"
method (a fresh interpreter: a worker's floating-point results cannot depend on what the parent
had imported). Each worker first runs `initializer(*initargs)` (load models once per process),
starts with one BLAS/OpenMP thread (threaded reductions vary their summation order with load)
and ignores SIGINT: on Ctrl-C the parent gets the `KeyboardInterrupt` and the pool is terminated.
`ordered_map(function, jobs, workers=K, initializer=f, initargs=a)` runs `function(job)` for each
job on such a pool and yields the results in job order whatever K. `function`, `initializer` and
every job and result must be picklable (module-level functions, plain data). A worker that uses
torch sets its own thread count in its initializer (`torch.set_num_threads(1)`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Processes started inside start with one BLAS/OpenMP thread; the parent's setting is restored."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _start_worker(initializer: Callable[..., None], initargs: tuple[Any, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    initializer(*initargs)


@contextlib.contextmanager
def worker_pool(workers: int, *, initializer: Callable[..., None], initargs: tuple[Any, ...] = ()) -> Iterator[multiprocessing.pool.Pool]:
    """A pool of `workers` spawned processes (see the module docstring): on leaving, its workers finish
    and exit; on an exception (Ctrl-C, a consumer that stops early) they are terminated at once.
    Terminating workers that were already exiting lost their semaphores' unregistration, which the
    resource tracker then reported as leaked."""
    context = multiprocessing.get_context("spawn")
    with single_threaded_children():
        pool = context.Pool(max(1, workers), initializer=_start_worker, initargs=(initializer, initargs))
    try:
        yield pool
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()


def ordered_map(
    function: Callable[[Job], Result],
    jobs: Iterable[Job],
    *,
    workers: int,
    initializer: Callable[..., None],
    initargs: tuple[Any, ...] = (),
) -> Iterator[Result]:
    """`function(job)` for every job, in job order, computed by `workers` spawned processes."""
    with worker_pool(workers, initializer=initializer, initargs=initargs) as pool:
        yield from pool.imap(function, jobs)
