"""Where the runs execute: every executor is a :class:`concurrent.futures.Executor`.

* ``local`` with one worker: a one-thread pool in this process (monkeypatches and debuggers see the runs);
* ``local`` with several workers: a process pool (``spawn`` start method; CasADi code generation
  is not thread-safe, casadi#2463, so parallel work uses processes);
* ``dask``: ``Client.get_executor()`` of the cluster at ``scheduler``, or of a
  ``distributed.LocalCluster`` of ``workers`` one-thread processes started here and closed afterwards.

:func:`executor_results` is the one submit/as_completed path they all go through.
"""
from __future__ import annotations

import logging
import multiprocessing
import os
import re
import signal
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Callable, Iterator, Optional

from .spec import CampaignError

EXECUTORS = ("local", "dask")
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


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: let the parent alone handle it (it cancels and shuts down).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _import_distributed():
    try:
        import distributed  # lazy: an optional dependency, and seconds of start-up for local campaigns
    except ImportError:
        raise CampaignError("executor 'dask' needs the 'distributed' package: pip install distributed "
                            "(or pip install 'hsv-casadi[dask]')") from None
    return distributed


@contextmanager
def open_executor(executor: str, workers: int, scheduler: Optional[str] = None) -> Iterator[Executor]:
    """A context yielding the :class:`concurrent.futures.Executor` for ``executor``; shut down on exit.

    Parameters
    ----------
    executor : str
        ``"local"`` or ``"dask"`` (checked by :func:`check_executor`).
    workers : int
        Local pool size (1: one thread of this process) or size of the local dask cluster.
    scheduler : str, optional
        Address of an existing dask scheduler; None with ``"dask"`` starts a ``LocalCluster``.
    """
    if executor == "local":
        pool = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="hsv-campaign") if workers == 1 else
                ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                    initializer=_worker_init))
        try:
            yield pool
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
                                               dashboard_address=None, silence_logs=logging.ERROR)
            client = distributed.Client(cluster, set_as_default=False)
    except (OSError, TimeoutError) as err:
        if cluster is not None:
            cluster.close()
        where = f"the dask scheduler at {scheduler}" if scheduler else "a local dask cluster"
        raise CampaignError(f"cannot connect to {where} within {CONNECT_TIMEOUT_S:g} s: "
                            f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    pool = client.get_executor(pure=False)
    try:
        yield pool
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
        raise CampaignError(f"run {rid} failed: {type(err).__name__}: {err}") from err


def executor_results(pool: Executor, fn: Callable, spec, ids: list) -> Iterator[dict]:
    """Submit ``fn(spec, id)`` for every id and yield the results as they complete.

    Closing the generator early (interruption, an exception in the consumer) cancels the runs
    not started yet; the executor's context then shuts it down.

    Parameters
    ----------
    pool : concurrent.futures.Executor
        From :func:`open_executor`.
    fn : callable(spec, run_id) -> dict
        The run function (:func:`sims.campaign.run.run_one`), picklable.
    spec : CampaignSpec
        The campaign.
    ids : list of str
        Run ids to compute.
    """
    futures = {pool.submit(fn, spec, rid): rid for rid in ids}
    try:
        for fut in as_completed(futures):
            yield _result(fut, futures[fut])
    finally:
        for fut in futures:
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
