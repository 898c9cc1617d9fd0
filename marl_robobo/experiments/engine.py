"""One way to run many runs: joblib, on local processes or on a cluster.

``backend="local"`` runs the jobs in joblib's process backend (loky) with ``workers``
processes; ``"dask"`` sends them to a ``dask.distributed`` scheduler at ``address`` (joblib's
Dask backend; without an address, a local cluster of ``workers`` processes); ``"ray"`` to a
Ray cluster (as Ray tasks of one CPU each, at most ``workers`` at a time; ``address`` as
``ray.init`` takes it: joblib's Ray backend cannot hand results back as they finish). Every job carries
everything it draws from (a run's protocol and seed), never the worker or the order it runs
in, so the results are the same on any backend and any worker count.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Callable

BACKENDS = ("local", "dask", "ray")


@dataclass(frozen=True)
class Failure:
    """A job that raised: its error in one line, and the traceback."""

    error: str
    traceback: str


def _indexed(function: Callable, index: int, args: tuple, cwd: str | None = None) -> tuple[int, Any]:
    _enter(cwd)
    return index, function(*args)


def _guarded(function: Callable, index: int, args: tuple, cwd: str | None = None) -> tuple[int, Any]:
    try:
        _enter(cwd)
        return index, function(*args)
    except Exception as err:  # noqa: BLE001 (reported, the other jobs go on)
        return index, Failure(f"{type(err).__name__}: {err}", traceback.format_exc())


def _enter(cwd: str | None) -> None:
    """Run a job in the caller's working directory, so that its relative paths mean what they
    meant there: a worker process outlives the call that started it (joblib keeps its pool),
    and the caller may have moved since. A remote worker without that folder stays where it is."""
    if cwd is not None and os.path.isdir(cwd):
        os.chdir(cwd)


@contextlib.contextmanager
def _stopping_workers_on_sigterm():
    """A SIGTERM (from ``kill``, ``timeout`` or a batch scheduler) ends the call as Ctrl-C
    does, the workers stopped with it: by default it would end this process alone, and the
    local workers would go on with the jobs already handed to them, writing into run folders
    no one watches. The process exits with status 143 (128 + SIGTERM), its runs resumable as
    after any interruption."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread takes signals
        yield
        return

    def stop(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _backend(backend: str, address: str | None, workers: int | None):
    import joblib

    if backend == "local":
        with joblib.parallel_config(backend="loky", n_jobs=workers or -1):
            yield
    elif backend == "dask":
        from dask.distributed import Client, LocalCluster

        with contextlib.ExitStack() as stack:
            if address:
                client = stack.enter_context(Client(address))
            else:
                cluster = stack.enter_context(LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                                                           host="127.0.0.1", dashboard_address=None))  # fmt: skip
                client = stack.enter_context(Client(cluster))
            with joblib.parallel_config(backend="dask", wait_for_workers_timeout=60):
                yield client
    elif backend == "ray":
        try:
            import ray
        except ImportError:
            raise ImportError("the Ray backend needs Ray: pip install 'ray[default]'") from None
        ray.init(address=address, ignore_reinit_error=True)
        try:
            yield
        finally:
            ray.shutdown()
    else:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")


def run_jobs(
    function: Callable, jobs: list[tuple], workers: int | None = None, backend: str = "local", address: str | None = None,
    progress: bool = True, desc: str = "runs", catch: bool = False, unit: str = "run",
) -> list:  # fmt: skip
    """``function(*job)`` for every job, on the backend; the results in the order of ``jobs``
    (the progress bar counts them in ``unit``).

    With ``catch``, a job that raises gives a :class:`Failure` in its place and the others go
    on (the progress bar counts the failures); without, the first failure is raised as it was.
    ``workers=1`` on the local backend runs the jobs in this process, one after the other.
    """
    from joblib import Parallel, delayed
    from tqdm import tqdm

    results: list = [None] * len(jobs)
    failed = 0
    call = _guarded if catch else _indexed
    in_process = backend == "local" and workers == 1
    with tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress, file=sys.stderr) as bar, _stopping_workers_on_sigterm():
        with contextlib.nullcontext() if in_process else _backend(backend, address, workers):
            if in_process:
                outcomes = (call(function, i, args) for i, args in enumerate(jobs))
            else:
                cwd = os.getcwd()
                if backend == "ray":
                    outcomes = _ray_outcomes(call, function, jobs, cwd, workers)
                else:
                    outcomes = Parallel(return_as="generator_unordered")(delayed(call)(function, i, args, cwd) for i, args in enumerate(jobs))
            for index, result in outcomes:
                if isinstance(result, Failure):
                    failed += 1
                    bar.set_postfix_str(f"{failed} failed")
                results[index] = result
                bar.update()
    return results


def _ray_outcomes(call: Callable, function: Callable, jobs: list[tuple], cwd: str, workers: int | None):
    """``call(function, i, job, cwd)`` for every job as Ray tasks, at most ``workers`` in flight
    (all when None), yielding each outcome as it finishes."""
    import ray

    task = ray.remote(num_cpus=1)(call)
    queue = list(enumerate(jobs))[::-1]
    pending: list = []
    while queue or pending:
        while queue and (workers is None or len(pending) < workers):
            index, args = queue.pop()
            pending.append(task.remote(function, index, args, cwd))
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])
