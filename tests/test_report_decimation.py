"""The report's plot decimation: each equal bucket of a long series keeps its minimum and maximum, in time order."""
import numpy as np

from sims import report as rp


def test_a_long_series_keeps_every_buckets_extremes_in_time_order_and_a_nan_bucket_once():
    rng = np.random.default_rng(4)
    n, points = 10_007, 100  # 50 buckets of 200-201 samples
    t = np.arange(n) * 0.05
    y = rng.standard_normal(n)
    y[1000:1201] = np.nan  # bucket 5 is all NaN (edges at multiples of n / 50)
    y[3000] = np.nan  # a NaN inside a bucket is skipped
    td, yd = rp._decimate(t, y, points)
    edges = np.linspace(0, n, points // 2 + 1).astype(int)
    expected = []
    for a, b in zip(edges[:-1], edges[1:]):  # the oracle: each bucket written out
        seg = y[a:b]
        if np.isnan(seg).all():
            expected.append(a)
            continue
        ok = np.flatnonzero(~np.isnan(seg))
        lo, hi = a + ok[np.argmin(seg[ok])], a + ok[np.argmax(seg[ok])]
        expected += sorted((lo, hi))
    assert np.array_equal(td, t[expected]) and np.array_equal(yd, y[expected], equal_nan=True)
    assert np.all(np.diff(td) >= 0) and td.size == 2 * 50 - 1
    assert np.nanmax(yd) == np.nanmax(y) and np.nanmin(yd) == np.nanmin(y)


def test_a_short_series_is_returned_as_it_is():
    t, y = np.arange(100.0), np.sin(np.arange(100.0))
    td, yd = rp._decimate(t, y, 100)
    assert td is t and yd is y
