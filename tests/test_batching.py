"""Campaign batching: runs grouped per task, uncertainty sampled per batch, the same bytes whatever the grouping."""
import numpy as np
import pytest

from sims import campaign as mc
from sims import scenarios
from sims.uncertainty import UncertaintySettings, sample_uncertainty, sample_uncertainty_batch

TINY = mc.CampaignSpec(runs=5, seed=3, duration=4.0)


def test_batched_uncertainty_is_bit_for_bit_the_single_seed_one():
    seeds = [0, 3, 3, 17, 123456]
    for duration, dt, settings in ((800.1, 0.1, UncertaintySettings()), (7.3, 0.05, UncertaintySettings(correlation_time=2.0))):
        t, values = sample_uncertainty_batch(duration, dt, seeds, settings)
        assert values.shape == (len(seeds), t.size, 5)
        for seed, v in zip(seeds, values):
            ts, vs = sample_uncertainty(duration, dt, seed, settings)
            np.testing.assert_array_equal(ts, t)
            np.testing.assert_array_equal(vs, v)
    assert not np.array_equal(values[0], values[1])


def test_run_batch_uses_the_prefetched_realizations_and_gives_run_one_records(monkeypatch):
    ids = TINY.run_ids()[:3]
    alone = [mc.run_one(TINY, rid) for rid in ids]

    def refuse(*args, **kwargs):
        raise AssertionError("a batched run sampled its uncertainty alone")

    monkeypatch.setattr(scenarios, "sample_uncertainty", refuse)
    batched = mc.run_batch(TINY, ids)
    assert [r["id"] for r in batched] == ids
    for a, b in zip(alone, batched):
        assert {k: v for k, v in a.items() if k not in ("timing", "envelopes")} == \
               {k: v for k, v in b.items() if k not in ("timing", "envelopes")}
        for k in a["envelopes"]:
            np.testing.assert_array_equal(a["envelopes"][k], b["envelopes"][k])
    assert scenarios._PREFETCHED == {}  # dropped at the end of the batch
    with pytest.raises(AssertionError, match="alone"):
        mc.run_one(TINY, ids[0])


def test_campaign_file_is_the_same_for_any_batch_size(tmp_path):
    files = []
    for batch in (1, 2, 5):
        out = mc.run_campaign(TINY, tmp_path / f"b{batch}", workers=1, progress=False, plots=False, batch=batch)
        files.append(out.path.read_bytes())
        assert out.computed == TINY.run_ids()
    assert files[0] == files[1] == files[2]
    with pytest.raises(mc.CampaignError, match="batch must be an integer >= 1"):
        mc.run_campaign(TINY, tmp_path / "bad", workers=1, progress=False, plots=False, batch=0)


def test_default_batch_keeps_every_worker_busy_and_bounds_a_task():
    assert mc.default_batch(36, 2) == 5  # 8 tasks for 2 workers
    assert mc.default_batch(3, 2) == 1
    assert mc.default_batch(100_000, 2) == 16
    assert mc.default_batch(1, 1) == 1


def test_cli_batch_flag_is_checked_before_anything_is_written(tmp_path, capsys):
    from hsv_casadi.cli import main
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "2", "--duration", "1", "--batch", "0", "--quiet", "--out", str(out)]) == 2
    assert "--batch must be an integer >= 1, got 0" in capsys.readouterr().err and not out.exists()
