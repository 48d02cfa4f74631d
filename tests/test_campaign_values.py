"""What a campaign reports besides its readings: the outcome's optional parts, the summary's saturation and
allocator-fallback lines, and which kappa run of a multi-kappa realization stopped."""
from pathlib import Path

from sims import campaign as mc


def test_an_outcome_needs_only_what_every_campaign_has_and_its_optional_parts_are_its_own():
    first = mc.CampaignOutcome(None, Path("c.npz"), ["seed-00001"], [], Path("timing.json"))
    second = mc.CampaignOutcome(None, Path("d.npz"), [], ["seed-00001"], Path("timing.json"))
    assert (first.figures, first.wall_time_s, first.table) == ({}, 0.0, {})
    first.figures["envelope"] = Path("envelope.png")
    first.table["csv"] = Path("runs.csv")
    assert second.figures == {} and second.table == {}  # a fresh dict each, not one shared default


def test_the_campaign_summary_counts_allocator_fallbacks_and_saturated_samples_recomputed_from_the_records(tmp_path):
    """format_summary's saturation and fallback lines, against a count made here from the saved records: six
    synthetic runs, two of them with QP allocator fallbacks (3 and 4), elevator saturation drawn at random."""
    import numpy as np

    from tests.test_report import _fake_result

    spec = mc.CampaignSpec(runs=6, seed=1, duration=2.0)
    rng = np.random.default_rng(11)
    records = []
    for k, rid in enumerate(spec.run_ids()):
        r = _fake_result(spec, rid, rng)
        r["metrics"][0]["allocator_fallbacks"] = {1: 3, 4: 4}.get(k, 0)
        mc.save_run(tmp_path, spec, r)
        records.append(r)
    lines = mc.format_summary(mc.load_campaign(mc.build_campaign_file(tmp_path, spec))).splitlines()
    assert "  allocator fallbacks: 7 in 2 runs" in lines
    el = [r["metrics"][0]["saturated_elevator_samples"] for r in records]
    sat = [ln for ln in lines if ln.startswith("  saturated: ")]
    assert len(sat) == 1 and f"elevator {sum(e > 0 for e in el)} runs ({sum(el)} samples)" in sat[0]


def test_a_multi_kappa_run_that_stops_in_one_kappa_run_names_that_run_in_its_message(monkeypatch):
    """paper-case1 flies four kappa runs per realization; when one of them stops, the record's message says which
    (its own label), so a campaign of paper-case1 points at the kappa that diverged.  The real simulation, with
    its third run's metrics marked as stopped."""
    real = mc.run.simulate_scenario

    def third_stopped(scenario, options, progress):
        result = real(scenario, options, progress=progress)
        result.metrics[2]["diverged"] = "alpha left its envelope"
        return result

    monkeypatch.setattr(mc.run, "simulate_scenario", third_stopped)
    rec = mc.run_one(mc.CampaignSpec(scenario="paper-case1", runs=1, duration=2.0), "seed-00001")
    labels = [m["label"] for m in rec["metrics"]]
    assert labels == ["κ = 0", "κ = 0.3", "κ = 0.6", "κ = 1"]
    assert rec["status"] == "diverged" and rec["message"] == "κ = 0.6: alpha left its envelope"
