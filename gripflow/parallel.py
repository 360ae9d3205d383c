"""Running independent tasks on local processes or a Ray cluster (shared by collection and labelling).

Tasks are module-level functions with plain, picklable arguments. Results come
back as they finish; at most ``workers`` tasks run at once. On Ray a task is
retried when its worker process dies.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from gripflow.errors import CollectError, GripflowError

__all__ = ["BACKENDS", "MAX_WORKERS", "run_tasks"]

BACKENDS = ("local", "ray")
MAX_WORKERS = 1024  # tasks at once; more would only queue

#: Every worker is one task on one core: BLAS thread pools inside workers only oversubscribe the
#: machine, and OpenBLAS's busy-waiting threads can then spin for minutes (seen in scipy's Qhull).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run_tasks(fn: Callable, calls: Iterable[tuple], *, workers: int = 1, backend: str = "local",
              address: str | None = None, processes: bool = False) -> Iterator:
    """Yield ``fn(*args)`` for every ``args`` in ``calls``, in completion order.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by reference).
    calls : iterable of tuple
        Consumed lazily: at most twice ``workers`` calls are submitted ahead of the results.
    workers : int
        Tasks at once: local processes (1 runs in this process), or Ray tasks in
        flight (a local Ray cluster is started with this many CPUs).
    backend : {"local", "ray"}
    address : str, optional
        Ray cluster address (``"auto"`` joins a running one).
    processes : bool
        Local backend: run even a single worker in a process of its own (as two or more always
        are), e.g. to time one worker against several like for like.
    """
    if backend not in BACKENDS:
        raise CollectError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if not 1 <= workers <= MAX_WORKERS:
        raise CollectError(f"--workers must be between 1 and {MAX_WORKERS}, got {workers}")
    if backend == "ray":
        yield from _ray(fn, calls, workers, address)
    elif workers == 1 and not processes:
        for args in calls:
            yield fn(*args)
    else:
        yield from _local(fn, calls, workers)


def _local(fn, calls, workers) -> Iterator:
    for key, value in WORKER_ENV.items():  # spawned workers inherit the environment at start
        os.environ.setdefault(key, value)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    todo = iter(calls)
    running: set = set()
    finished = False
    try:
        while True:
            for args in todo:
                running.add(pool.submit(fn, *args))
                if len(running) >= 2 * workers:
                    break
            if not running:
                finished = True
                return
            done, running = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    raise CollectError("a worker process died (killed, or out of memory?); finished work is "
                                       "kept: run the same command again to resume") from None
                yield result
    finally:
        if not finished:  # stopped early (Ctrl-C, an error, close()): stop the workers rather than wait for them
            for fut in running:
                fut.cancel()
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


def _ray(fn, calls, workers, address) -> Iterator:
    import ray

    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, logging_level="ERROR", **kwargs)
    # retried when a worker process dies
    task = ray.remote(num_cpus=1, max_retries=3, runtime_env={"env_vars": WORKER_ENV})(fn)
    todo = iter(calls)
    refs: list = []
    try:
        while True:
            for args in todo:
                refs.append(task.remote(*args))
                if len(refs) >= workers:
                    break
            if not refs:
                return
            done, refs = ray.wait(refs, num_returns=1)
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayTaskError as exc:
                cause = exc.as_instanceof_cause()
                raise cause if isinstance(cause, GripflowError) else CollectError(f"task failed: {exc}") from None
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
