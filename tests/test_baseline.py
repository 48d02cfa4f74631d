"""The fixed-gain baseline: designed poles, rest at trim, tracking on the paper's scenario."""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.control.baseline import BaselineSettings, baseline_gains, build_baseline
from sims import SCENARIOS, SimulationOptions, simulate_scenario


@pytest.fixture(scope="module")
def point(case2_trim):
    return case2_trim


def test_gains_place_the_design_poles(point):
    g = baseline_gains(point.x, point.u)
    from hsv_casadi.core.linearize import linearize_trim
    A = linearize_trim(point).A
    M_alpha, M_q = A[4, 2], A[4, 4]
    pitch = np.roots([1, g.k_q - M_q, g.k_theta - M_alpha, g.k_i_theta])
    np.testing.assert_allclose(np.sort_complex(pitch), np.sort_complex(np.r_[np.roots([1, 1.8, 1.3]), -0.5]), atol=1e-9)
    s = BaselineSettings()
    gamma = np.roots([1, g.Z_alpha * (1 + g.k_p_gamma), g.Z_alpha * g.k_i_gamma])
    np.testing.assert_allclose(np.abs(gamma), s.flight_path_bandwidth, rtol=1e-9)
    np.testing.assert_allclose(-gamma.real / np.abs(gamma), s.flight_path_damping, rtol=1e-9)
    V = np.roots([1, g.X_beta * g.k_p_V - A[0, 0], g.X_beta * g.k_i_V])
    np.testing.assert_allclose(np.abs(V), s.velocity_bandwidth, rtol=1e-9)


def test_baseline_rests_at_trim(point):
    ctrl = build_baseline(point.x, point.u)
    assert ctrl.kind == "baseline" and ctrl is build_baseline(point.x, point.u)
    c0 = ctrl.initial_state(point.x, point.u, 0.2, point.V, 0.0)
    c1, u, _ = (np.asarray(v).ravel() for v in ctrl.step(c0, point.x, point.V, 0.0, 0.2))
    np.testing.assert_allclose(u, point.u, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c1, c0, atol=1e-15)


def test_baseline_tracks_the_nominal_scenario():
    sc = dataclasses.replace(SCENARIOS["paper-case2"], duration=400.0)
    m = simulate_scenario(sc, SimulationOptions(nominal=True, controller_kind="baseline"), progress=False).metrics[0]
    assert m["max_abs_gamma_error_deg"] < 0.05 and m["max_abs_V_error_mps"] < 2.0  # what the baseline must meet
    # Measured 2026-12-22: 0.0174353 deg and 0.540137 m/s; the run is deterministic, so like the L1 goldens a drift
    # beyond rel 1e-4 is a change in the baseline, the plant or the integration (the bound above alone allowed 3x).
    assert m["max_abs_gamma_error_deg"] == pytest.approx(0.0174353, rel=1e-4)
    assert m["max_abs_V_error_mps"] == pytest.approx(0.540137, rel=1e-4)


def test_the_built_baseline_carries_the_settings_vehicle_and_aero_it_was_built_for(point):
    """The Controller's fields are the objects passed in (a field mix-up would hand the vehicle to whatever
    reads the settings, e.g. the period dt)."""
    from hsv_casadi.control.controller import ControllerSettings
    from hsv_casadi.core.params import AeroCoefficients, VehicleParams

    settings = ControllerSettings(dt=0.005)
    params = dataclasses.replace(VehicleParams(), elevator_limit=0.3)
    aero = AeroCoefficients()
    ctrl = build_baseline(point.x, point.u, settings, params=params, aero=aero)
    assert ctrl.kind == "baseline"
    assert ctrl.settings == settings and ctrl.params == params and ctrl.aero == aero
    assert type(ctrl.settings) is ControllerSettings and type(ctrl.params) is VehicleParams
    assert ctrl.settings.dt == 0.005 and ctrl.params.elevator_limit == 0.3


def test_designs_at_two_trims_share_one_step_and_one_flight_and_differ_only_in_their_initial_state(point):
    """A design is the controller state ``baseline_design`` that its ``init`` fills (the gains of its own trim),
    so designs at different trims fly one step and one compiled flight: a campaign from uncertain trims
    compiles once."""
    from dataclasses import fields

    from hsv_casadi.control.baseline import DESIGN_PART, BaselineGains
    from sims.driver import flight_key
    from trim import trim

    other = trim(5000.0, 40000.0, 0.0, 0.2)
    a, b = build_baseline(point.x, point.u), build_baseline(other.x, other.u)
    assert a is not b and a.step is b.step
    assert flight_key(a, 4) == flight_key(b, 4)
    designs = []
    for ctrl, p in ((a, point), (b, other)):
        c0 = ctrl.initial_state(p.x, p.u, 0.2, p.V, 0.0)
        g = baseline_gains(p.x, p.u)
        designs.append(c0[ctrl.layout[DESIGN_PART]])
        np.testing.assert_array_equal(designs[-1], [getattr(g, f.name) for f in fields(BaselineGains)])
        c1, u, _ = (np.asarray(v).ravel() for v in ctrl.step(c0, p.x, p.V, 0.0, 0.2))
        np.testing.assert_allclose(u, p.u, rtol=1e-12, atol=1e-15)  # each design rests at its own trim
        np.testing.assert_array_equal(c1[ctrl.layout[DESIGN_PART]], designs[-1])  # and carries its gains
    assert np.count_nonzero(~np.isclose(designs[0], designs[1], rtol=1e-3)) == 11  # all but k_i_theta (pole-set)
