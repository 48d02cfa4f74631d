"""A local dask cluster whose client cannot connect is closed, and the campaign stops with one line."""
from types import SimpleNamespace

import pytest

from sims.campaign import executors
from sims.campaign.spec import CampaignError


def test_a_local_cluster_is_closed_when_its_client_cannot_connect(monkeypatch):
    made = []

    class FakeCluster:
        def __init__(self, **kwargs):
            self.kwargs, self.closed = kwargs, False
            made.append(self)

        def close(self):
            self.closed = True

    def client(*args, **kwargs):
        raise TimeoutError("Timed out trying to connect to tcp://127.0.0.1:1\nmore detail")

    fake = SimpleNamespace(LocalCluster=FakeCluster, Client=client)
    monkeypatch.setattr(executors, "_import_distributed", lambda: fake)
    with pytest.raises(CampaignError) as err:
        with executors.open_executor("dask", 3):
            pytest.fail("no executor may be yielded")
    assert str(err.value) == ("cannot connect to a local dask cluster within 5 s: Timed out trying to connect to "
                              "tcp://127.0.0.1:1")  # its first line
    (cluster,) = made
    assert cluster.closed and cluster.kwargs["n_workers"] == 3 and cluster.kwargs["threads_per_worker"] == 1
