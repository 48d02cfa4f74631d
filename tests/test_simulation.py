"""Closed-loop scenarios: the acceptance figures of the paper's Section 4 reproduction."""
import dataclasses
import json
import math

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.control.controller import ControllerSettings, build_controller
from sims import SCENARIOS, SimulationDiverged, SimulationOptions, run_closed_loop, scenario_figures, simulate_scenario
from sims.closed_loop import EXOGENOUS_NAMES
from sims.plots import LIMIT_GID


@pytest.fixture(scope="module")
def nominal_case2():
    return simulate_scenario(SCENARIOS["paper-case2"], SimulationOptions(nominal=True), progress=False)


def short(name, duration):
    return dataclasses.replace(SCENARIOS[name], duration=duration)


def test_nominal_case2_meets_the_acceptance_bounds(nominal_case2):
    m = nominal_case2.metrics[0]
    assert m["samples"] == 800_000  # the whole 800 s at 1 kHz
    assert m["max_abs_gamma_error_deg"] < 0.1
    assert m["max_abs_V_error_mps"] < 5.0
    # Golden values (README, docs/FIDELITY.md); the run is deterministic, so a drift here is a change
    # in the model, controller or integration, not noise.
    assert m["max_abs_V_error_mps"] == pytest.approx(0.379536, rel=1e-4)
    assert m["max_abs_gamma_error_deg"] == pytest.approx(0.056584, rel=1e-4)
    h = nominal_case2.runs[0].history
    assert abs(h["V_r"][-1] - 5090.28) < 0.5 and abs(math.degrees(h["gamma_r"][-1])) < 0.01  # last step settled
    assert abs(h["V_error"][-1]) < 0.05 and abs(math.degrees(h["gamma_error"][-1])) < 0.005


def test_nominal_case2_allocation_follows_the_filtered_kappa(nominal_case2):
    h = nominal_case2.runs[0].history
    P = nominal_case2.options.params
    nozzle = h["model_thrust"] * P.nozzle_arm * np.sin(h["phi"])
    elevator = h["model_dynamic_pressure"] * P.reference_area * P.mean_chord * P.elevator_coefficient * h["delta_e"]
    demanded = P.pitch_inertia * h["delta_M_c"]
    np.testing.assert_allclose(nozzle + elevator, demanded, rtol=1e-9, atol=1e-6)  # eq. (34)-(35), no saturation
    np.testing.assert_allclose(nozzle, h["kappa_f"] * demanded, rtol=1e-9, atol=1e-6)
    assert h["kappa_f"][np.searchsorted(h["t"], 270.0)] == pytest.approx(0.2, abs=1e-9)
    assert h["kappa_f"][np.searchsorted(h["t"], 500.0)] == pytest.approx(0.8, abs=1e-3)
    assert h["kappa_f"][-1] == pytest.approx(0.5, abs=1e-3)


def test_estimates_stay_inside_their_projection_sets(nominal_case2):
    h = nominal_case2.runs[0].history
    settings = nominal_case2.options.controller
    for loop in (settings.pitch, settings.flight_path, settings.velocity):
        for est in ("omega", "chi", "sigma"):
            lo, hi = getattr(loop.bounds, est)
            v = h[f"{loop.name}.{est}"]
            assert v.min() >= lo and v.max() <= hi


def test_seeded_run_reproduces_exactly_and_seeds_differ():
    sc = short("paper-case2", 150.0)
    a = simulate_scenario(sc, SimulationOptions(seed=7), progress=False)
    b = simulate_scenario(sc, SimulationOptions(seed=7), progress=False)
    c = simulate_scenario(sc, SimulationOptions(seed=8), progress=False)
    strip = lambda m: {k: v for k, v in m.items() if k != "wall_time_s"}  # noqa: E731
    assert strip(a.metrics[0]) == strip(b.metrics[0])
    np.testing.assert_array_equal(a.runs[0].history["gamma_error"], b.runs[0].history["gamma_error"])
    np.testing.assert_array_equal(a.uncertainty, b.uncertainty)
    assert a.metrics[0]["max_abs_gamma_error_deg"] != c.metrics[0]["max_abs_gamma_error_deg"]


def test_halving_the_step_changes_peak_errors_by_less_than_one_percent():
    sc = short("paper-case2", 250.0)  # V step and first gamma step, with uncertainty
    base = simulate_scenario(sc, SimulationOptions(seed=3), progress=False).metrics[0]
    finer_plant = simulate_scenario(sc, SimulationOptions(seed=3, substeps=2), progress=False).metrics[0]
    finer_all = simulate_scenario(sc, SimulationOptions(seed=3, controller=ControllerSettings(dt=5e-4)),
                                  progress=False).metrics[0]
    # Measured 2026-12-22 (seed 3, 250 s): two RK4 substeps change the peaks by 2.8e-11 (V) and 2.3e-13 (gamma)
    # relative, halving the controller period too by 2.2e-5 and 1.25e-4; tolerances a few times those (was 1e-2).
    for other, rtol in ((finer_plant, 1e-10), (finer_all, 5e-4)):
        for k in ("max_abs_V_error_mps", "max_abs_gamma_error_deg"):
            assert other[k] == pytest.approx(base[k], rel=rtol), k
    assert finer_all["max_abs_gamma_error_deg"] != pytest.approx(base["max_abs_gamma_error_deg"], rel=1e-6)  # dt reached


def test_case1_runs_four_kappa_settings_with_the_same_throttle():
    res = simulate_scenario(short("paper-case1", 150.0), SimulationOptions(nominal=True), progress=False)
    assert [m["kappa"] for m in res.metrics] == [0.0, 0.3, 0.6, 1.0]
    # Section 4.2: the throttle history is (nearly) the same for all kappa; the nozzle share grows with kappa.
    beta = np.array([r.history["beta_c"] for r in res.runs])
    assert np.max(np.abs(beta - beta[0])) < 0.01
    phi_peak = [abs(m["phi_min_deg"]) for m in res.metrics]
    de_peak = [abs(m["delta_e_min_deg"]) for m in res.metrics]
    assert phi_peak[0] == 0.0 and all(np.diff(phi_peak) > 0) and all(np.diff(de_peak) < 0)


def test_figures_have_units_one_line_per_run_and_a_legend():
    res = simulate_scenario(short("paper-case1", 20.0), SimulationOptions(nominal=True), progress=False)
    figs = scenario_figures(res)
    assert set(figs) == {"references", "tracking_errors", "controls", "states", "uncertainty"}
    for name in ("tracking_errors", "controls", "states"):
        axes = [a for a in figs[name].axes if a.get_visible()]
        for ax in axes:
            assert "[" in ax.get_ylabel() and ax.get_xlabel() in ("", "time [s]")
            runs = [ln for ln in ax.get_lines() if ln.get_gid() != LIMIT_GID]
            assert len(runs) == 4 and {ln.get_linewidth() for ln in runs} == {1.2}  # one per kappa, 1.2 pt
            assert {ln.get_linewidth() for ln in ax.get_lines() if ln.get_gid() == LIMIT_GID} <= {0.9}  # limits thinner
        legend = axes[0].get_legend()
        assert legend is not None and [t.get_text() for t in legend.get_texts()][:4] == [
            "κ = 0", "κ = 0.3", "κ = 0.6", "κ = 1"]
        assert [a.get_title(loc="left")[:3] for a in axes] == ["(a)", "(b)", "(c)", "(d)"][:len(axes)]
    p = res.options.params
    limits = {a.get_title(loc="left")[:3]: sorted(ln.get_ydata()[0] for ln in a.get_lines() if ln.get_gid() == LIMIT_GID)
              for a in figs["controls"].axes}
    assert limits["(a)"] == [p.throttle_min, p.throttle_max]
    assert limits["(b)"] == pytest.approx([-20.0, 20.0]) and limits["(c)"] == pytest.approx([-15.0, 15.0])
    assert limits["(d)"] == []
    assert figs["controls"].axes[1].get_title(loc="left") == "(b) elevator  (limits -20, 20)"
    # the 7-inch figures of a run read alike: every legend in 8 pt, the references' too
    for name in ("references", "tracking_errors", "controls", "states"):
        for legend in (a.get_legend() for a in figs[name].axes if a.get_legend() is not None):
            assert {t.get_fontsize() for t in legend.get_texts()} == {8.0}, name
    assert [t.get_text() for t in figs["references"].axes[1].get_legend().get_texts()] == [
        "command", r"reference $\gamma_r$ (39)"]
    assert [a.get_title(loc="left") for a in figs["references"].axes] == [r"(a) $V_r$", r"(b) $\gamma_r$"]
    # the time axis is labelled under the bottom row only (the panels share it)
    for name, fig in figs.items():
        for ax in fig.axes:
            bottom = ax.get_subplotspec().is_last_row()
            assert ax.get_xlabel() == ("time [s]" if bottom else ""), (name, ax.get_title(loc="left"))
    for name in ("references", "tracking_errors", "controls", "states"):
        axes = [a for a in figs[name].axes if a.get_visible()]
        assert {a._left_title.get_fontsize() for a in axes} == {10.0}, name  # panel letters in 10 pt
        assert all(axes[0].get_shared_x_axes().joined(axes[0], a) for a in axes), name  # one time axis


def test_nan_stops_the_simulation_and_says_where(nominal_trim):
    point = nominal_trim
    ctrl = build_controller()
    X0 = np.r_[point.x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]

    def exogenous(a, b):
        w = np.tile(np.r_[point.V, 0.0, 0.0, np.ones(5)][:, None], (1, b - a))
        w[len(EXOGENOUS_NAMES) - 5, (np.arange(a, b) >= 1500)] = np.nan  # C_L multiplier NaN from t = 1.5 s
        return w

    with pytest.raises(SimulationDiverged, match=r"t = 1\.50[0-9]* s"):
        run_closed_loop(ctrl, X0, exogenous, 3000, chunk=1000)


def test_simulate_cli_writes_metrics_histories_and_figures(capsys, tmp_path):
    code = main(["simulate", "--scenario", "paper-case1", "--duration", "5", "--nominal", "--quiet", "--json",
                 "--out", str(tmp_path)])
    out = capsys.readouterr()
    assert code == 0 and "backend: compiled" in out.err
    d = json.loads(out.out)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert d["scenario"] == saved["scenario"] == "paper-case1" and len(saved["runs"]) == 4
    for k in ("kappa", "max_abs_V_error_mps", "max_abs_gamma_error_deg", "gamma_error_pct_of_step",
              "rms_V_error_mps", "rms_gamma_error_deg", "delta_e_min_deg", "phi_max_deg",
              "saturated_elevator_samples", "wall_time_s"):
        assert k in saved["runs"][0]
    z = np.load(tmp_path / "histories.npz")
    assert "run3/phi" in z.files and len(z["run0/t"]) == 100
    for f in ("references.png", "tracking_errors.png", "controls.png", "states.png", "uncertainty.png",
              "uncertainty.csv"):
        assert (tmp_path / f).stat().st_size > 0


def test_l1_check_cli(capsys):
    assert main(["l1-check", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["G_theta_L1_norm"] == pytest.approx(0.48635, abs=1e-4)
    assert d["condition_18_holds"] is True and d["L_chi"] == 1.9
    assert main(["l1-check", "--json", "--L-chi", "2.5"]) == 1  # issue 13: a failed check exits 1
    assert json.loads(capsys.readouterr().out)["condition_18_holds"] is False


def test_csv_rows_are_savetxts_text_byte_for_byte():
    """``uncertainty.csv`` is written by ``csv_rows`` (constant columns formatted once): np.savetxt's exact text."""
    import io

    from sims.scenarios import csv_rows, uncertainty_realization
    rng = np.random.default_rng(7)
    tables = [np.column_stack(uncertainty_realization(20.0, opt))
              for opt in (SimulationOptions(nominal=True), SimulationOptions(seed=5), SimulationOptions(uncertainty_corner=3))]
    tables += [np.array([[0.0, -0.0, np.nan, np.inf], [-0.0, -0.0, np.nan, -np.inf], [1e-300, -0.0, np.nan, 5e-324]]),
               np.array([[0.0], [-0.0], [0.0]]), np.full((3, 2), -0.0), np.full((2, 2), 0.1 + 0.2), np.zeros((0, 3)),
               rng.standard_normal((50, 4)) * 10.0 ** rng.integers(-12, 12, (50, 4))]
    for table in tables:
        expected = io.StringIO()
        np.savetxt(expected, table, fmt="%.10g", delimiter=",")
        assert "".join(row + "\n" for row in csv_rows(table)) == expected.getvalue()


@pytest.mark.parametrize("data, limits, view_holds", [
    ((1.5, 1.9), (0.0, 2.0), (1.5, 2.0)),     # only the upper limit within one span: in view, the lower far off
    ((0.1, 0.5), (0.0, 10.0), (0.0, 0.5)),    # only the lower limit near
    ((-1.0, 1.0), (-1.5, 1.5), (-1.5, 1.5)),  # both near
    ((0.2, 0.3), (-20.0, 20.0), (0.2, 0.3)),  # both far off: the axis stays the runs'
])
def test_a_panel_keeps_its_runs_in_view_and_shows_the_limits_within_one_span(data, limits, view_holds):
    """_panels: the y range always holds every run sample, and a limit within one span of the runs' range is
    in view too; a farther one leaves the axis to the runs (it is drawn off-view, named in the title)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from types import SimpleNamespace

    from sims.plots import _panels

    t = np.linspace(0.0, 1.0, 11)
    y = np.linspace(*data, 11)
    result = SimpleNamespace(schedules=[SimpleNamespace(label="run")], runs=[SimpleNamespace(history={"t": t, "y": y})])
    fig = _panels(plt, result, [("y", 1.0, "y [-]", "(a) y")], "title", {"y": limits})
    lo, hi = fig.axes[0].get_ylim()
    plt.close(fig)
    assert lo <= view_holds[0] and hi >= view_holds[1]
    far = [v for v in limits if v < view_holds[0] or v > view_holds[1]]
    assert all(v < lo or v > hi for v in far)  # a limit beyond one span stays off the runs' axis


def test_a_runs_compute_time_is_the_time_inside_the_chunk_calls():
    """compute_time_s (what hsv bench reports as the loop's own speed) is positive and part of the wall time (the
    chunk loop is the same Python for both backends; the VM needs no compiler)."""
    options = SimulationOptions(nominal=True, backend="vm")
    run = simulate_scenario(dataclasses.replace(SCENARIOS["paper-case2"], duration=2.0), options,
                            progress=False).runs[0]
    assert 0.0 < run.compute_time_s <= run.wall_time_s
