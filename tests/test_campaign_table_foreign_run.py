"""The campaign table's multiplier statistics when a run file in the folder belongs to another campaign: that
run's statistics are sampled again (its own realization), never another run's stored ones."""
import numpy as np

from sims import campaign as mc
from sims import scenarios
from sims.campaign import table as tb

SPEC = mc.CampaignSpec(runs=3, seed=1, duration=20.0)


def _result(spec, rid, g, multipliers=None):
    kind, number = mc.parse_run_id(rid, spec.n_corners)
    m = {"max_abs_gamma_error_deg": g, "max_abs_V_error_mps": 40 * g, "gamma_error_pct_of_step": g / 0.011,
         "rms_gamma_error_deg": g / 3, "rms_V_error_mps": 12 * g, "delta_e_min_deg": -3.0, "delta_e_max_deg": 2.0,
         "phi_min_deg": -1.0, "phi_max_deg": 4.0, "beta_c_max": 0.3, "saturated_throttle_samples": 0,
         "saturated_elevator_samples": 0, "saturated_nozzle_samples": 0}
    env = np.full(spec.n_envelope, g, dtype=np.float32)
    return {"id": rid, "kind": kind, "seed": number, "corner": None, "status": "ok", "message": None,
            "metrics": [m], "diverged_at_s": None, "reproduce": spec.reproduce_command(rid),
            "envelopes": {"abs_V_error_mps": 40 * env, "abs_gamma_error_deg": env}, "timing": {},
            "multipliers": multipliers}


def test_a_run_file_of_another_campaign_is_sampled_again_not_given_the_previous_runs_statistics(tmp_path):
    for k, rid in enumerate(SPEC.run_ids()):
        mc.save_run(tmp_path, SPEC, _result(SPEC, rid, 0.01 * (k + 1)))
    campaign = mc.load_campaign(mc.build_campaign_file(tmp_path, SPEC))
    sampled = tb.multiplier_statistics(campaign)  # every run's realization sampled again
    assert scenarios._PREFETCHED == {}  # the batch's realizations are dropped after it (1032 runs would keep GBs)
    first, foreign, last = SPEC.run_ids()
    assert sampled[first] != sampled[foreign]
    # the first and last files hold their statistics; the middle one is a 30-s campaign's run of the same id
    for rid in (first, last):
        mc.save_run(tmp_path, SPEC, _result(SPEC, rid, 0.01, {n: list(v) for n, v in sampled[rid].items()}))
    other = mc.CampaignSpec(runs=3, seed=1, duration=30.0)
    mc.save_run(tmp_path, other, _result(other, foreign, 0.02, {n: [9.0, 9.0, 9.0] for n in sampled[foreign]}))
    assert tb.multiplier_statistics(campaign, tmp_path) == sampled
