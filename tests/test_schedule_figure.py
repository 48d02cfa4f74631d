"""``hsv l1-check --controller l1-scheduled --plot``: the schedule figure draws the schedules and the trims they fit."""
import numpy as np
import pytest

import hsv_casadi.control.schedule_figure as sf
from hsv_casadi.control.scheduled import ScheduleSettings, build_scheduled_controller, grid_trims
from hsv_casadi.core.effectiveness import thrust_coefficient_slope
from hsv_casadi.core.params import AeroCoefficients, VehicleParams


@pytest.fixture(scope="module")
def figure():
    captured = []
    with pytest.MonkeyPatch.context() as m:
        m.setattr(sf, "save_figure", lambda fig, path: captured.append(fig) or path)
        sf.plot_schedule("unused.png")
    return np.array(captured[0].axes).reshape(2, 3)


def _xy(line):
    return np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)


def test_the_velocity_panels_show_the_grid_trims_and_the_constant_scheduled_gain(figure):
    ctrl = build_scheduled_controller()
    vs, grid = ctrl.velocity_schedule, grid_trims(ScheduleSettings(), VehicleParams(), AeroCoefficients())
    slope = np.array([float(thrust_coefficient_slope(b, AeroCoefficients())) for b in grid.beta])
    g_trims = grid.V_beta / (grid.qbar * slope)  # g_V of each grid trim, from its definition
    q_dots, g_dots = _xy(figure[1, 0].get_lines()[1])
    np.testing.assert_allclose(q_dots, grid.qbar / 1e3, rtol=1e-15)
    np.testing.assert_allclose(g_dots, g_trims * 1e3, rtol=1e-12)
    q_curve, g_curve = _xy(figure[1, 0].get_lines()[0])
    assert q_curve.min() <= q_dots.min() and q_curve.max() >= q_dots.max()  # the fit drawn over every trim
    # the B-spline through the trims: the sampled curve, interpolated in log q_bar, meets each dot (measured 5.9e-5)
    np.testing.assert_allclose(np.interp(np.log(q_dots), np.log(q_curve), g_curve), g_dots, rtol=5e-4)
    # in the loop's own units the input gain is G0 / b_V on both thrust branches and at every trim (27.73)
    design = vs.omega_design
    assert design == pytest.approx(27.7347, abs=1e-4)
    for line in figure[1, 2].get_lines()[:3]:
        np.testing.assert_allclose(_xy(line)[1], design, rtol=1e-12)  # measured spread 5e-16
    lo, hi = ctrl.settings.velocity.bounds.omega
    assert [float(_xy(ln)[1][0]) for ln in figure[1, 1].get_lines()[3:]] == [lo, hi] == [5.0, 100.0]
    for ax in (figure[1, 1], figure[1, 2]):  # the adaptation's bounds: thin red dashes, labelled once
        bounds = [ln for ln in ax.get_lines() if ln.get_color() == "r"]
        assert [float(_xy(ln)[1][0]) for ln in bounds] == [lo, hi]
        assert all(ln.get_linestyle() == "--" and ln.get_linewidth() == 0.8 for ln in bounds)
        assert [ln.get_label() for ln in bounds][0] == "omega_hat bounds [5, 100]"


def test_the_flight_path_panel_shows_its_grid_trims(figure):
    sc = build_scheduled_controller().schedule
    q_dots, g_dots = _xy(figure[0, 0].get_lines()[1])
    np.testing.assert_allclose(q_dots, sc.qbar / 1e3, rtol=1e-15)
    np.testing.assert_allclose(g_dots, sc.g * 1e3, rtol=1e-15)
    q_curve, g_curve = _xy(figure[0, 0].get_lines()[0])  # the fit through them (measured 1.2e-4 off, 400 samples)
    np.testing.assert_allclose(np.interp(np.log(q_dots), np.log(q_curve), g_curve), g_dots, rtol=5e-4)


def test_every_panel_is_drawn_over_q_bar_in_kpa_with_its_quantity_and_title(figure):
    assert [a.get_xlabel() for a in figure.flat] == ["q_bar [kPa]"] * 6
    assert [a.get_ylabel() for a in figure.flat] == [
        "g = Z_alpha V / q_bar [1e-3 m/(Pa s^2)]", "omega_gamma = Z_alpha / b_gamma", "k_gamma",
        "g_V = (dV_dot/dbeta) / (q_bar C_T') [1e-3 m^2/kg]", "(dV_dot/dbeta) / b_V", "omega_V in the loop's units"]
    assert [a.get_title() for a in figure.flat] == [
        "B-spline in log q_bar", "real input gain of the gamma loop", "scheduled k_gamma (paper: 12)",
        "velocity: B-spline in log q_bar", "velocity: real input gain per beta",
        "velocity: scheduled input gain (27.7)"]
    assert [a.get_xscale() for a in figure.flat] == ["log"] * 6


def test_the_gain_panels_curves_are_over_q_bar_in_kpa_at_each_speed(figure):
    """Panels (b) omega_gamma and (c) k_gamma: one curve per speed, q_bar (5..600 kPa) on x, the quantity on y; the
    k_gamma curve at the paper's speed passes the design k_gamma 12 x gain_factor at the paper's trim q_bar."""
    from hsv_casadi.core.params import NOMINAL_ALTITUDE, NOMINAL_SPEED
    from trim import trim

    for ax in (figure[0, 1], figure[0, 2]):
        lines = ax.get_lines()[:3]
        assert [ln.get_label() for ln in lines] == [f"V = {V:.0f} m/s" for V in (NOMINAL_SPEED, 4840.0, 5090.0)]
        for ln in lines:
            q, _ = _xy(ln)
            np.testing.assert_allclose(q[[0, -1]], [5.0, 600.0], rtol=1e-12)
    q, k = _xy(figure[0, 2].get_lines()[0])
    q0 = trim(NOMINAL_SPEED, NOMINAL_ALTITUDE).dynamic_pressure / 1e3
    # at the paper's trim the scheduled gain is the design's 12 x 1.4 (the curve sampled at 400 points in log q_bar)
    assert np.interp(np.log(q0), np.log(q), k) == pytest.approx(12 * ScheduleSettings().gain_factor, rel=1e-3)


def test_the_schedule_grid_is_trimmed_on_the_studys_own_vehicle():
    """grid_trims trims the vehicle it is given (a heavier one trims at more alpha), not the default one."""
    import dataclasses

    from hsv_casadi.control.scheduled import grid_trims
    from trim import trim

    s, aero = ScheduleSettings(), AeroCoefficients()
    heavy = dataclasses.replace(VehicleParams(), mass=1.1 * VehicleParams().mass)
    grid, default = grid_trims(s, heavy, aero), grid_trims(s, VehicleParams(), aero)
    for i in (0, grid.h.size // 2, -1):
        direct = trim(s.schedule_speed, float(grid.h[i]), 0.0, 0.0, params=heavy, aero=aero)
        assert (grid.alpha[i], grid.beta[i], grid.qbar[i]) == (direct.alpha, direct.beta, direct.dynamic_pressure)
    k = int(np.flatnonzero(default.h == grid.h[0])[0])
    assert grid.alpha[0] > default.alpha[k]
