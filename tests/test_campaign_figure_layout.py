"""The campaign figures as a reader takes them in: the envelope drawn at the size of the committed
docs/figures/montecarlo_l1_envelope.png, panels lettered at the left like every figure of the project, the median
as a step line at the runs' 1.2 pt, a log axis that shows the median down to 1e-5 of the largest error, and
histograms of 2 sqrt(n) bins (at least 5, at most 30).

Synthetic records (real run files and campaign file): the figures are under test, not the flights.
"""
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from sims import campaign as mc

ROOT = Path(__file__).resolve().parents[1]


def _campaign(folder, spec, rng):
    """Every run ok; the random runs' peak gamma errors lognormal, the corners' envelopes decay to ~1e-10."""
    for rid in spec.run_ids():
        kind, number = mc.parse_run_id(rid, spec.n_corners)
        g = float(rng.lognormal(-3, 0.3))
        m = {"max_abs_gamma_error_deg": g, "max_abs_V_error_mps": 40 * g, "gamma_error_pct_of_step": g / 0.011,
             "rms_gamma_error_deg": g / 3, "rms_V_error_mps": 12 * g, "delta_e_min_deg": -3.0,
             "delta_e_max_deg": 2.0, "phi_min_deg": -1.0, "phi_max_deg": 4.0, "beta_c_max": 0.3,
             "saturated_throttle_samples": 0, "saturated_elevator_samples": 0, "saturated_nozzle_samples": 0}
        n = spec.n_envelope
        env = (rng.random(n) * g if kind == "seed" else g * np.geomspace(1.0, 1e-9, n)).astype(np.float32)
        mc.save_run(folder, spec, {
            "id": rid, "kind": kind, "seed": number if kind == "seed" else None,
            "corner": number if kind == "corner" else None, "status": "ok", "message": None, "metrics": [m],
            "diverged_at_s": None, "reproduce": spec.reproduce_command(rid),
            "envelopes": {"abs_V_error_mps": 40 * env, "abs_gamma_error_deg": env}, "timing": {}})
    return mc.load_campaign(mc.build_campaign_file(folder, spec))


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    spec = mc.CampaignSpec(runs=4, seed=1, corners=True, duration=200.0)  # 4 + 32 runs, 200 windows
    campaign = _campaign(tmp_path_factory.mktemp("mc-fig"), spec, np.random.default_rng(2))
    return {**mc.campaign_figures(campaign), "campaign": campaign}


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_the_envelope_is_drawn_at_the_size_of_the_committed_figure(figures):
    """plot_campaign writes at 110 dpi: 8 x 6 in is the 880 x 660 px of docs/figures/montecarlo_l1_envelope.png."""
    w, h = figures["envelope"].get_size_inches()
    assert (round(w * 110), round(h * 110)) == _png_size(ROOT / "docs" / "figures" / "montecarlo_l1_envelope.png")
    assert [ax.get_xlabel() for ax in figures["envelope"].axes] == ["", "time [s]"]
    assert figures["envelope"]._suptitle.get_fontsize() == figures["error_histograms"]._suptitle.get_fontsize() == 11


def test_the_panels_are_lettered_at_the_left_and_the_median_is_a_step_line_at_the_runs_width(figures):
    ax_V, ax_g = figures["envelope"].axes
    for ax, tag in ((ax_V, "(a) velocity tracking error"), (ax_g, "(b) flight-path tracking error")):
        assert ax.get_title(loc="left") == tag and ax.get_title() == "" and ax.get_title(loc="right") == ""
        assert ax._left_title.get_fontsize() == 10.0
        medians = [ln for ln in ax.get_lines() if ln.get_label().endswith(": median")]
        assert [ln.get_label() for ln in medians] == ["random realizations: median", "Table 1 corners: median"]
        for ln in medians:
            # as sims.plots draws every run (lw=1.2); the paper's 3.5 % line is the thinner dashed one (1.0)
            assert ln.get_linewidth() == 1.2 and ln.get_drawstyle() == "steps-post"
    (claim,) = [ln for ln in ax_g.get_lines() if ln.get_label().startswith("paper: 3.5 %")]
    assert claim.get_linewidth() == 1.0 and claim.get_linestyle() == "--"


def test_the_median_and_band_are_the_percentiles_of_the_stored_envelopes_in_double_precision(figures):
    """Each window's 5 %, 50 % and 95 % of the group's runs, computed in float64 from the float32 file (the last
    window repeated for the step drawing): equal to the last bit."""
    c = figures["campaign"]
    for ax, env in zip(figures["envelope"].axes, (c.abs_V_error_mps, c.abs_gamma_error_deg)):
        for label, mask in (("random realizations", ~c.is_corner & c.is_ok), ("Table 1 corners", c.is_corner & c.is_ok)):
            lo, med, hi = np.nanpercentile(np.asarray(env)[mask].astype(np.float64), [5, 50, 95], axis=0)
            (line,) = [ln for ln in ax.get_lines() if ln.get_label() == f"{label}: median"]
            np.testing.assert_array_equal(line.get_ydata(), np.r_[med, med[-1]])
            (band,) = [b for b in ax.collections if b.get_label().startswith(f"{label}: 5–95 %")]
            ys = band.get_paths()[0].vertices[:, 1]
            assert set(np.r_[hi, hi[-1]]) <= set(ys) and set(np.r_[lo, lo[-1]]) <= set(ys)


def test_the_log_axis_shows_the_medians_down_to_1e_5_of_the_largest_error(figures):
    """The corners' envelopes decay to ~1e-10 of their peak: the axis stops at 1e-5 of the largest error."""
    c = figures["campaign"]
    for ax, env in zip(figures["envelope"].axes, (c.abs_V_error_mps, c.abs_gamma_error_deg)):
        assert ax.get_yscale() == "log"
        data = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in ax.get_lines()
                               if ln.get_label().endswith(": median")])
        bottom, top = ax.get_ylim()
        assert bottom < top
        top_error = float(np.nanmax(np.asarray(env, float)))  # the largest error of any run
        assert bottom == pytest.approx(1e-5 * top_error, rel=1e-6)  # the autoscale reached ~1e-11: clamped
        assert top >= data.max() and bottom > data.min()


def test_the_histograms_have_two_sqrt_n_bins_at_least_5(figures, tmp_path):
    """36 finite values: 12 bins (each group drawn on the same edges); 4 values: 2 sqrt(4) = 4, so 5 bins."""
    for ax in figures["error_histograms"].axes:
        lefts = sorted({round(p.get_x(), 12) for p in ax.patches})
        assert len(lefts) == 12 and len(ax.patches) == 2 * 12
    small = _campaign(tmp_path, mc.CampaignSpec(runs=4, seed=1, duration=20.0), np.random.default_rng(3))
    for ax in mc.campaign_figures(small)["error_histograms"].axes:
        assert len(ax.patches) == 5
        values = small.scalar("max_abs_gamma_error_deg" if "gamma" in ax.get_xlabel() else "max_abs_V_error_mps")
        edges = [p.get_x() for p in ax.patches] + [ax.patches[-1].get_x() + ax.patches[-1].get_width()]
        assert edges[0] == pytest.approx(values.min()) and edges[-1] == pytest.approx(values.max())
        assert sum(p.get_height() for p in ax.patches) == 4
    assert math.isfinite(small.scalar("max_abs_V_error_mps").sum())


def test_the_campaign_figures_grids_are_as_light_as_in_every_figure(figures):
    """Every panel of the envelope and the histograms draws its grid at the project's alpha 0.3."""
    for name in ("envelope", "error_histograms"):
        for ax in figures[name].axes:
            lines = [g for g in ax.get_xgridlines() + ax.get_ygridlines() if g.get_visible()]
            assert lines and {g.get_alpha() for g in lines} == {0.3}, (name, ax.get_title(loc="left"))


def test_a_campaign_where_no_run_finished_says_so_on_its_histograms_and_in_the_report(tmp_path):
    """Every run diverged: the peak-error histograms and the report's 3.5 % histogram say "no run finished" instead
    of drawing empty axes."""
    from sims import report

    spec = mc.CampaignSpec(runs=2, seed=1, corners=False, duration=200.0)
    folder = tmp_path / "mc"
    for rid in spec.run_ids():
        kind, number = mc.parse_run_id(rid, spec.n_corners)
        env = np.full(spec.n_envelope, np.nan, np.float32)
        mc.save_run(folder, spec, {
            "id": rid, "kind": kind, "seed": number, "corner": None, "status": "diverged",
            "message": "simulation stopped at t = 12.0000 s", "metrics": [], "diverged_at_s": 12.0,
            "reproduce": spec.reproduce_command(rid), "envelopes": {"abs_V_error_mps": env, "abs_gamma_error_deg": env},
            "timing": {}})
    campaign = mc.load_campaign(mc.build_campaign_file(folder, spec))
    assert np.isnan(campaign.scalar("max_abs_gamma_error_deg")).all()
    texts = lambda fig: [t.get_text() for ax in fig.axes for t in ax.texts]  # noqa: E731
    histograms = mc.campaign_figures(campaign)["error_histograms"]
    assert texts(histograms).count("no run finished") == 2
    figures = dict(report._campaign_figures(campaign))
    assert texts(figures["Flight-path error against the paper's 3.5 % reading"]) == ["no run finished"]
    assert texts(figures["Peak tracking errors"]).count("no run finished") == 2


def test_the_per_run_scalars_follow_the_records_when_runs_are_added_or_the_list_replaced(figures):
    """Campaign.scalar is computed once per list of records, and again when that list grows in place or is
    replaced (the report asks many times; a stale cache would drop or repeat runs)."""
    import dataclasses

    campaign = dataclasses.replace(figures["campaign"], records=list(figures["campaign"].records))
    first = campaign.scalar("max_abs_gamma_error_deg")
    assert campaign.run_scalars() is campaign.run_scalars()  # cached
    campaign.records.append(dict(campaign.records[0]))
    grown = campaign.scalar("max_abs_gamma_error_deg")
    assert grown.size == first.size + 1 and grown[-1] == first[0]
    campaign.records[:] = campaign.records[:3]
    assert campaign.scalar("max_abs_gamma_error_deg").tolist() == first[:3].tolist()
