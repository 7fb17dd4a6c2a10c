"""Where campaign runs execute: a local process pool or dask.distributed.

Both yield one :class:`~sim.campaign.driver.RunOutcome` per run, in completion order. The worker function
is :func:`sim.campaign.driver.execute_task`, which never raises; an exception from the executor itself (a
worker process that died) becomes a failed outcome for that run. Code here starts processes: call
it from the program's main (the ``cislunar`` entry point), never at import time.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import re
import signal
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager

from sim.campaign.spec import RunOutcome, RunSpec
from sim.campaign.worker import execute_task, failed_outcome
from sim.errors import UserError

EXECUTORS = ("local", "dask")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_QUIET_WORKERS = {"distributed.worker.profile.enabled": False, "distributed.admin.system-monitor.gil.enabled": False}


def run_all(runs: Sequence[RunSpec], runner: str, executor: str = "local", workers: int = 1,
            address: str | None = None) -> Iterator[RunOutcome]:
    """Execute ``runs`` with ``runner`` ('module:function') and yield outcomes as they finish."""
    if not runs:
        return iter(())
    if workers < 1:
        raise UserError(f"--workers: must be at least 1 (got {workers})")
    if executor == "local":
        if address is not None:
            raise UserError("--address: only with --executor dask")
        return _local(runs, runner, workers)
    if executor == "dask":
        return _dask(runs, runner, workers, address)
    raise UserError(f"--executor: unknown {executor!r}; valid: {', '.join(EXECUTORS)}")


def require(executor: str) -> None:
    """Fail early, before any file is written, when ``executor`` is unknown or not installed."""
    if executor not in EXECUTORS:
        raise UserError(f"--executor: unknown {executor!r}; valid: {', '.join(EXECUTORS)}")
    if executor == "dask":
        _import_dask()


def _import_dask():
    """The dask and distributed modules, or a one-line error naming the extra that provides them."""
    try:
        import dask
        import distributed
    except ImportError:
        raise UserError("--executor dask needs the dask extra: pip install -e '.[dask]' "
                        "(or pip install 'dask[distributed]')") from None
    return dask, distributed


def _local(runs: Sequence[RunSpec], runner: str, workers: int) -> Iterator[RunOutcome]:
    """A ``spawn`` process pool of ``min(workers, len(runs))`` processes.

    On an interrupt (Ctrl-C, or the consumer stopping early) the queued runs are cancelled and the
    workers terminated at once, so the runs in flight are the only ones lost.
    """
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(runs)), mp_context=context,
                               initializer=_init_worker, initargs=(os.getpid(),))
    try:
        with _single_threaded_children():  # the workers start during the first submits
            futures: dict[Future, RunSpec] = {pool.submit(pool_task, runner, run): run for run in runs}
        for future in as_completed(futures):
            yield _outcome(future, futures[future])
    except BaseException:
        # ProcessPoolExecutor has no public terminate before Python 3.14: stop our own workers.
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        raise
    pool.shutdown(wait=True)


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Start child processes with one BLAS/OpenMP thread each (unless the user set a count).

    The same default as Dask's workers: one run per core, no oversubscription.
    """
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


PARENT_POLL_S: float = 1.0
"""How often a pool worker checks that its parent campaign process is still alive, s."""


def _init_worker(parent_pid: int) -> None:
    """Pool workers leave Ctrl-C to the parent, which cancels and terminates them (SIGTERM); SIGTERM
    unwinds the run (its temporary folder is removed) and ends the worker; a worker whose parent died
    (kill -9) sends itself SIGTERM within :data:`PARENT_POLL_S`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_terminated)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watch", daemon=True).start()


def _worker_terminated(signum: int, frame: object) -> None:
    raise KeyboardInterrupt("SIGTERM")


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os.kill(os.getpid(), signal.SIGTERM)


def pool_task(runner: str, run: RunSpec) -> RunOutcome:
    """:func:`execute_task` in a pool worker: an interrupt (SIGTERM) ends the worker process once the
    run's ``with`` blocks have removed its temporary folder (the parent is gone or cancelling)."""
    try:
        return execute_task(runner, run)
    except KeyboardInterrupt:
        os._exit(128 + signal.SIGTERM)


ADDRESS_PATTERN = re.compile(r"^(?:(tcp|tls|inproc|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def check_address(address: str) -> None:
    """A dask scheduler address ``[tcp://]HOST:PORT`` (port 1..65535), else UserError."""
    match = ADDRESS_PATTERN.match(address)
    if match is None or not 1 <= int(match.group(3)) <= 65535:
        raise UserError(f"--address: {address!r} is not a scheduler address; give HOST:PORT or tcp://HOST:PORT "
                        "(e.g. tcp://127.0.0.1:8786)")


def _dask(runs: Sequence[RunSpec], runner: str, workers: int,
          address: str | None) -> Iterator[RunOutcome]:
    """A dask.distributed client: a LocalCluster of single-threaded workers, or ``address``."""
    dask, distributed = _import_dask()
    cluster = None
    if address is None:
        # The workers' statistical profiler samples every thread's stack every 10 ms under the GIL
        # and the GIL monitor every 1 ms: a few percent of a CPU-bound Python run, for a dashboard
        # this cluster does not serve. An existing scheduler (``address``) keeps its own settings.
        with dask.config.set(_QUIET_WORKERS):
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.WARNING)
        client = distributed.Client(cluster)
    else:
        check_address(address)
        try:
            client = distributed.Client(address, timeout=10)
        except (OSError, ValueError, TimeoutError) as exc:
            raise UserError(f"--address: cannot reach a dask scheduler at {address} ({exc})") from None
    token = uuid.uuid4().hex[:8]
    try:
        futures = [client.submit(execute_task, runner, run, key=f"run-{run.run_id}-{token}")
                   for run in runs]
        by_key = {future.key: run for future, run in zip(futures, runs, strict=True)}
        for future in distributed.as_completed(futures):
            yield _outcome(future, by_key[future.key])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _outcome(future: Future, run: RunSpec) -> RunOutcome:
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - the worker died; record it and go on
        return failed_outcome(run, exc)
