"""A campaign's local dask cluster: it takes any free port for its dashboard (HTTP) server (with port 8787 taken, by
a user's own dask or another campaign, it starts without dask's "Port 8787 is already in use" warning), and an
error inside the campaign cancels the runs still in flight."""
import socket
import warnings

from sims.campaign import executors


def test_a_local_cluster_starts_quietly_while_port_8787_is_taken():
    taken = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        try:
            taken.bind(("", 8787))
            taken.listen(1)
        except OSError:
            pass  # already taken by another process: the same situation
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with executors.open_executor("dask", 1) as (pool, window):
                assert pool.submit(sum, [1, 2, 3]).result(timeout=60) == 6 and window == 2
        assert [str(w.message) for w in caught if "8787" in str(w.message)] == []
    finally:
        taken.close()


def test_a_campaign_stopped_by_an_error_cancels_its_pending_runs_instead_of_waiting_for_them():
    """Leaving the executor on an error (a failed save, Ctrl-C) cancels what is queued or running: with three 10-s
    runs in flight on one worker, the campaign stops in seconds (measured 4.0 s, most of it the cluster's close
    with a busy worker), not after the 30 s they would take."""
    import time

    start = None
    try:
        with executors.open_executor("dask", 1) as (pool, _):
            futures = [pool.submit(time.sleep, 10.0) for _ in range(3)]
            time.sleep(0.5)  # the first has started
            start = time.perf_counter()
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        stopped = time.perf_counter() - start
    assert stopped < 12.0, f"took {stopped:.1f} s"
    assert all(f.cancelled() or f.done() for f in futures)
