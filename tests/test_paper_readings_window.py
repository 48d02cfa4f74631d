"""The "after transients" reading of the paper's 3.5 %: the peak |gamma - gamma_r| over the last 100 s of each
segment between gamma command steps and of the last one, which ends with the run's last sample (t = duration)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sims import SCENARIOS
from sims.scenarios import paper_readings


def _run(t, err):
    gr = np.where(t >= 100.0, math.radians(0.8), 0.0)
    return SimpleNamespace(history={"t": t, "gamma_error": err, "gamma_r": gr})


def test_the_last_window_ends_with_the_runs_last_sample():
    scenario = SCENARIOS["paper-case2"]  # gamma steps at 100, 350, 600 s; 800 s; largest step 1.1 deg
    t = np.linspace(0.0, 800.0, 16001)  # the 20-Hz log, both ends included
    err = np.full(t.size, math.radians(1e-3))
    err[-1] = math.radians(0.02)  # the largest error at t = 800 s exactly
    err[np.searchsorted(t, 120.0)] = math.radians(0.5)  # inside a transient (not in any last-100-s window)
    r = paper_readings(_run(t, err), scenario)
    assert r["after_transients_max_abs_gamma_error_deg"] == pytest.approx(0.02, rel=1e-12)
    assert r["after_transients_gamma_error_pct_of_step"] == pytest.approx(100 * 0.02 / 1.1, rel=1e-12)
    err[-1] = math.radians(1e-3)
    assert paper_readings(_run(t, err), scenario)["after_transients_max_abs_gamma_error_deg"] == \
        pytest.approx(1e-3, rel=1e-12)


def test_each_window_starts_at_its_first_sample_100_s_before_the_next_step():
    """The window of the segment ending at the 350-s step is [250, 350] s, both ends included: a peak exactly at
    250 s (and one exactly at the 350-s step) counts, one a sample before 250 s does not."""
    scenario = SCENARIOS["paper-case2"]
    t = np.linspace(0.0, 800.0, 16001)
    t[[5000, 7000]] = 250.0, 350.0  # exactly (20-Hz samples)
    for index, counted in ((5000, True), (7000, True), (4999, False)):
        err = np.full(t.size, math.radians(1e-3))
        err[index] = math.radians(0.3)
        got = paper_readings(_run(t, err), scenario)["after_transients_max_abs_gamma_error_deg"]
        assert got == pytest.approx(0.3 if counted else 1e-3, rel=1e-12), t[index]
