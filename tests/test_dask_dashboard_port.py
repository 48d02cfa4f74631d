"""A campaign's local dask cluster takes any free port for its dashboard (HTTP) server: with port 8787 taken (a
user's own dask, another campaign) it starts without dask's "Port 8787 is already in use" warning."""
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
