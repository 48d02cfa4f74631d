"""Campaign statistics of multi-kappa records, against a recomputation from the histories themselves.

A ``paper-case1`` run record holds four kappa runs.  Each campaign run is flown again here with every step
logged; its per-run scalars (worst over the four kappa runs of each error, deflection and throttle peak),
saturation counts and 1-s error envelopes are recomputed from those histories with NumPy, and compared
with what ``campaign.npz`` stores (records, ``Campaign.scalar``, envelopes, aggregates).
"""
import dataclasses
import math

import numpy as np
import pytest

from sims import campaign as mc
from sims.scenarios import simulate_scenario

# The nozzle limit (2.72 deg) lies between the kappa = 1 trim (2.712 deg) and that run's peak (2.727 deg): only the
# last kappa run of a record saturates, so a statistic that reads part of a record misses it.
SPEC = mc.CampaignSpec(scenario="paper-case1", runs=2, seed=11, corners=False, duration=6.0,
                       vehicle={"nozzle_limit": math.radians(2.72)})
SCALAR_KEYS = ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "rms_gamma_error_deg", "rms_V_error_mps",
               "max_abs_delta_e_deg", "max_abs_phi_deg", "max_beta_c")


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("case1")
    mc.run_campaign(SPEC, out, workers=1, progress=False, plots=False)
    return mc.load_campaign(out / "campaign.npz")


def recomputed(spec, run_id):
    """Per-kappa-run statistics of one campaign run, from histories logged at every step."""
    kind, number = mc.parse_run_id(run_id)
    options = spec.options(kind, number)
    dt = options.controller.dt
    every = dataclasses.replace(options, log_interval=dt)
    result = simulate_scenario(spec.scenario_object(), every, progress=False)
    per_kappa = []
    for run in result.runs:
        h = run.history
        eV, eg = h["V"] - h["V_r"], h["gamma"] - h["gamma_r"]
        per_kappa.append({
            "max_abs_V_error_mps": np.max(np.abs(eV)), "max_abs_gamma_error_deg": math.degrees(np.max(np.abs(eg))),
            "rms_V_error_mps": np.sqrt(np.mean(eV**2)), "rms_gamma_error_deg": math.degrees(np.sqrt(np.mean(eg**2))),
            "max_abs_delta_e_deg": math.degrees(np.max(np.abs(h["delta_e"]))),
            "max_abs_phi_deg": math.degrees(np.max(np.abs(h["phi"]))), "max_beta_c": np.max(h["beta_c"]),
            **{f"saturated_{e}_samples": int(np.sum(h[f"sat_{e}"] > 0.5)) for e in ("throttle", "elevator", "nozzle")},
        })
    # The stored envelopes come from the 20 Hz log: 1-s maxima of its samples, the worst over the kappa runs.
    step = int(round(options.log_interval / dt))
    n_env = spec.n_envelope
    env = {k: np.full(n_env, -np.inf) for k in ("V", "gamma")}
    for run in result.runs:
        h = run.history
        t = h["t"][::step]
        idx = np.floor(t + 1e-9).astype(int)
        for key, e, scale in (("V", h["V"] - h["V_r"], 1.0), ("gamma", h["gamma"] - h["gamma_r"], 180 / math.pi)):
            for k, value in zip(idx, np.abs(e[::step]) * scale):
                env[key][k] = max(env[key][k], value)
    return per_kappa, env, len(result.runs)


def test_stored_statistics_of_multi_kappa_records_equal_a_recomputation(campaign):
    assert campaign.ids == SPEC.run_ids() and all(campaign.is_ok)
    worst_from_later_kappa = set()
    mine = {k: [] for k in SCALAR_KEYS}
    sat_total = {e: 0 for e in ("throttle", "elevator", "nozzle")}
    for i, rid in enumerate(campaign.ids):
        per_kappa, env, n_kappa = recomputed(SPEC, rid)
        record = campaign.records[i]
        assert n_kappa == 4 and len(record["metrics"]) == 4  # paper-case1: four kappa settings per record
        for key in SCALAR_KEYS:
            values = [p[key] for p in per_kappa]
            worst = max(values)
            mine[key].append(worst)
            # Measured: the every-step histories reproduce the in-code statistics to 3e-15 relative (RMS: the
            # order of the sums differs); the peaks are the same samples.
            assert campaign.scalar(key)[i] == pytest.approx(worst, rel=1e-12, abs=1e-15), (rid, key)
            if int(np.argmax(values)) > 0:
                worst_from_later_kappa.add(key)
        for j, p in enumerate(per_kappa):
            for e in sat_total:
                assert record["metrics"][j][f"saturated_{e}_samples"] == p[f"saturated_{e}_samples"], (rid, j, e)
                sat_total[e] += p[f"saturated_{e}_samples"]
        np.testing.assert_array_equal(campaign.abs_V_error_mps[i], env["V"].astype(np.float32))
        np.testing.assert_array_equal(campaign.abs_gamma_error_deg[i], env["gamma"].astype(np.float32))
    # The check has teeth: several scalars take their worst value from a kappa run after the first.
    assert len(worst_from_later_kappa) >= 3, worst_from_later_kappa
    assert sat_total["nozzle"] > 0
    a = campaign.aggregates
    for key in SCALAR_KEYS:
        assert a["percentiles"][key]["random"] == pytest.approx(mc.percentiles(mine[key]), rel=1e-12), key
    for e, total in sat_total.items():
        assert a["saturation"][e]["samples"] == total
    assert a["worst"]["max_abs_V_error_mps"]["id"] == campaign.ids[int(np.argmax(mine["max_abs_V_error_mps"]))]
