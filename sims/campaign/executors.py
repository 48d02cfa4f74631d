"""Where the runs execute: every executor is a :class:`concurrent.futures.Executor`.

* ``local`` with one worker: :class:`InProcessExecutor`, each run in this process's main thread
  (Ctrl-C stops it at once; monkeypatches and debuggers see the runs);
* ``local`` with several workers: a process pool (``spawn`` start method; CasADi code generation
  is not thread-safe, casadi#2463, so parallel work uses processes);
* ``dask``: ``Client.get_executor()`` of the cluster at ``scheduler``, or of a
  ``distributed.LocalCluster`` of ``workers`` one-thread processes started here and closed afterwards.

:func:`executor_results` is the one submit/wait path they all go through; it keeps a bounded
window of runs in flight, so a campaign of 1e5 runs does not hold 1e5 futures.
"""
from __future__ import annotations

import ctypes
import logging
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Callable, Iterator, Optional

from hsv_casadi.core.options import EXECUTORS

from .spec import CampaignError, WorkerLostError

#: Seconds allowed for connecting to a dask scheduler given by address (a wrong address fails this fast).
CONNECT_TIMEOUT_S = 5.0
#: ``tcp://host:port`` or ``host:port`` (host a name, an IPv4 address or a bracketed IPv6 address).
_SCHEDULER_ADDRESS = re.compile(r"^(tcp://)?(?P<host>[A-Za-z0-9][A-Za-z0-9._-]*|\[[0-9A-Fa-f:.]+\]):(?P<port>\d{1,5})$")


def check_executor(executor: str, workers: Optional[int], scheduler: Optional[str]) -> None:
    """Check the executor choice before any work: name, worker count, scheduler address form.

    Parameters
    ----------
    executor : str
        ``"local"`` or ``"dask"``.
    workers : int, optional
        Worker processes, >= 1.
    scheduler : str, optional
        Dask scheduler address ``tcp://host:port`` or ``host:port`` (dask only; None starts a local cluster).
    """
    if executor not in EXECUTORS:
        raise CampaignError(f"executor must be 'local' or 'dask', got {executor!r}")
    if executor == "local" and scheduler:
        raise CampaignError("--scheduler is only used with --executor dask")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        m = _SCHEDULER_ADDRESS.match(str(scheduler))
        if not m or not 1 <= int(m.group("port")) <= 65535:
            raise CampaignError(f"--scheduler {scheduler!r} is not a scheduler address; expected tcp://host:port or "
                                "host:port with port in [1, 65535]")
    if executor == "dask":
        _import_distributed()  # a missing package is reported before any work


#: A worker whose parent died ends within this many seconds (it would otherwise run on, orphaned).
ORPHAN_EXIT_S = 1.0


def _worker_init(parent: Optional[int] = None) -> None:
    # Ctrl-C reaches the whole process group: let the parent alone handle it (it cancels and shuts down).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent(parent if parent is not None else os.getppid())


def _exit_with_parent(parent: int) -> None:
    """End this worker when ``parent`` is gone: the kernel's parent-death signal on Linux, and a watcher
    thread everywhere (checked every :data:`ORPHAN_EXIT_S` s; a worker has no state worth keeping)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # died before the request took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(ORPHAN_EXIT_S)
        os._exit(1)

    threading.Thread(target=watch, name="hsv-orphan-watch", daemon=True).start()


def _import_distributed():
    try:
        import distributed  # lazy: an optional dependency, and seconds of start-up for local campaigns
    except ImportError:
        raise CampaignError("executor 'dask' needs the 'distributed' package: pip install distributed "
                            "(or pip install 'hsv-casadi[dask]')") from None
    return distributed


class InProcessExecutor(Executor):
    """An executor that runs each submitted call at once, in the calling thread.

    The one-worker case of the local executor: :func:`executor_results` submits one run at a
    time to it, so each result is saved before the next run starts, and a KeyboardInterrupt
    raised inside a run propagates from :meth:`submit` immediately.
    """

    def submit(self, fn, /, *args, **kwargs):
        fut = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as err:  # KeyboardInterrupt and SystemExit propagate
            fut.set_exception(err)
        return fut


@contextmanager
def open_executor(executor: str, workers: int, scheduler: Optional[str] = None) -> Iterator[tuple]:
    """A context yielding ``(executor, window)``: the :class:`concurrent.futures.Executor` and how many
    runs to keep in flight on it; the executor is shut down on exit.

    Parameters
    ----------
    executor : str
        ``"local"`` or ``"dask"`` (checked by :func:`check_executor`).
    workers : int
        Local pool size (1: one thread of this process) or size of the local dask cluster.
    scheduler : str, optional
        Address of an existing dask scheduler; None with ``"dask"`` starts a ``LocalCluster``.
    """
    with safe_import_path_for_children():
        yield from _open(executor, workers, scheduler)


@contextmanager
def safe_import_path_for_children():
    """Worker processes started meanwhile do not put the working folder first on their import path.

    A spawned worker runs ``python -c ...``, which puts the working folder at ``sys.path[0]``, so a
    user's ``multiprocessing.py`` or ``trim.py`` there would run in every worker.  ``PYTHONSAFEPATH``
    (Python >= 3.11) drops that entry; a value the user set is kept, and the variable is restored after.
    """
    before = os.environ.get("PYTHONSAFEPATH")
    os.environ["PYTHONSAFEPATH"] = before or "1"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("PYTHONSAFEPATH", None)


def _open(executor: str, workers: int, scheduler: Optional[str]) -> Iterator[tuple]:
    """The body of :func:`open_executor` (the executor and its in-flight window)."""
    if executor == "local":
        pool = (InProcessExecutor() if workers == 1 else
                ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_worker_init, initargs=(os.getpid(),)))
        try:
            yield pool, (1 if workers == 1 else 2 * workers)  # 2 per worker: none idles while results are saved
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    distributed = _import_distributed()
    cluster = None
    try:
        if scheduler:
            client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        else:
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=":0",  # any free port: never clash with 8787
                                               silence_logs=logging.ERROR)
            client = distributed.Client(cluster, set_as_default=False)
    except (OSError, TimeoutError) as err:
        if cluster is not None:
            cluster.close()
        where = f"the dask scheduler at {scheduler}" if scheduler else "a local dask cluster"
        raise CampaignError(f"cannot connect to {where} within {CONNECT_TIMEOUT_S:g} s: "
                            f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    pool = client.get_executor(pure=False)
    # An existing cluster may grow: its current thread count (x2), but at least as many as a local cluster.
    window = 2 * max(workers, sum(client.nthreads().values())) if scheduler else 2 * workers
    try:
        yield pool, window
    finally:
        pool.shutdown(wait=False)  # cancels what is still pending (all done on success)
        client.close()
        if cluster is not None:
            cluster.close()


def _result(fut, rid: str):
    try:
        return fut.result()
    except (KeyboardInterrupt, NotImplementedError):
        raise
    except Exception as err:
        label = _label(rid)
        if _worker_lost(err):
            raise WorkerLostError(f"a worker process ended while it ran {label} (killed, or out of memory); the "
                                  "finished runs are saved") from None
        raise CampaignError(f"run {label} failed: {type(err).__name__}: {err}") from err


def _label(rid) -> str:
    """A run id, or a batch of them, as messages name it."""
    return ", ".join(rid) if isinstance(rid, (list, tuple)) else rid


def _worker_lost(err: BaseException) -> bool:
    """``err`` says the worker process itself died: a broken local pool, or dask's KilledWorker."""
    return isinstance(err, BrokenExecutor) or type(err).__name__ == "KilledWorker"


def executor_results(pool: Executor, fn: Callable, spec, ids: list, window: int = 1) -> Iterator[dict]:
    """Submit ``fn(spec, id)`` for the ids, at most ``window`` at a time, and yield the results as they complete.

    A result is yielded (and saved by the caller) before the next run is submitted in its
    place.  Closing the generator early (interruption, an exception in the consumer) cancels
    the runs in flight that have not started; the executor's context then shuts it down.

    Parameters
    ----------
    pool : concurrent.futures.Executor
        From :func:`open_executor`.
    fn : callable(spec, run_id) -> dict
        The run function (:func:`sims.campaign.run.run_one`), picklable.
    spec : CampaignSpec
        The campaign.
    ids : list
        What to pass as ``fn``'s second argument: run ids, or batches (lists) of them.
    window : int
        Runs in flight at most (from :func:`open_executor`).
    """
    todo = iter(ids)
    running = {}  # future -> run id, in submission order

    def fill() -> None:
        for rid in todo:
            try:
                running[pool.submit(fn, spec, rid)] = rid
            except BrokenExecutor:  # a worker died between two results
                raise WorkerLostError(f"a worker process ended before {_label(rid)} could start (killed, or out of "
                                      "memory); the finished runs are saved") from None
            if len(running) >= window:
                return

    try:
        fill()
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in [f for f in running if f in done]:
                yield _result(fut, running.pop(fut))
            fill()
    finally:
        for fut in running:
            fut.cancel()


def default_workers(workers: Optional[int], pending: int) -> int:
    """Worker count: ``workers`` (default: the CPU count), never more than the runs to compute.

    Parameters
    ----------
    workers : int, optional
        Asked-for count.
    pending : int
        Runs left to compute.
    """
    return max(1, min(workers or os.cpu_count() or 1, pending))
