import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsv_casadi.core.errors import InputRangeError, TrimInfeasibleError
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import VehicleParams
from tests.conftest import NOMINAL_H, NOMINAL_V
from tests.reference_model import xdot as reference_xdot
from trim import RESIDUAL_TOLERANCE, trim, trim_map, trim_sweep


def _assert_is_trim(point, rel=1e-9):
    """Independent check: the reference model's derivatives vanish at the returned point."""
    xd = reference_xdot(point.x, point.u, point.p)
    g = vehicle_model().params.gravitational_parameter / (point.h + vehicle_model().params.earth_radius) ** 2
    assert abs(xd[0]) <= rel * 10 * g  # V_dot, against gravity-sized accelerations
    assert abs(xd[3]) * point.V <= rel * 10 * g  # gamma_dot
    assert abs(xd[4]) <= 1e-9  # q_dot, rad/s^2
    assert point.x[4] == 0 and point.x[6] == 0 and point.u[0] == point.x[5]


def test_nominal_trim_reproduces_published_values(nominal_trim):
    t = nominal_trim
    assert t.alpha == pytest.approx(0.03123, abs=1e-5)
    assert t.beta == pytest.approx(0.1762, abs=1e-4)
    assert t.delta_e == pytest.approx(-0.00694, abs=1e-5)
    assert t.phi == 0.0
    assert t.residual <= RESIDUAL_TOLERANCE
    assert t.theta == t.alpha
    _assert_is_trim(t)


@pytest.mark.parametrize("kappa", [0.0, 0.3, 0.6, 1.0])
def test_nozzle_supplies_kappa_of_the_control_moment(kappa):
    t = trim(NOMINAL_V, NOMINAL_H, 0.0, kappa)
    P = VehicleParams()
    nozzle_moment = t.thrust * P.nozzle_arm * math.sin(t.phi)
    assert nozzle_moment == pytest.approx(kappa * t.control_moment, rel=1e-9, abs=1e-6)
    _assert_is_trim(t)


def test_allocation_sweep_is_monotonic():
    pts = [trim(NOMINAL_V, NOMINAL_H, 0.0, k) for k in np.linspace(0, 1, 6)]
    de = [p.delta_e for p in pts]
    phi = [p.phi for p in pts]
    assert all(np.diff(de) > 0) and de[-1] == pytest.approx(0.0, abs=1e-15)  # delta_e < 0 shrinks to 0
    assert all(np.diff(phi) < 0)  # nozzle takes over the nose-down moment


def test_fixed_deflections_are_held():
    t = trim(NOMINAL_V, NOMINAL_H, fix_nozzle=0.01)
    assert t.phi == 0.01 and t.mode == "fixed_nozzle"
    _assert_is_trim(t)
    t2 = trim(NOMINAL_V, NOMINAL_H, fix_elevator=-0.004)
    assert t2.delta_e == pytest.approx(-0.004, abs=1e-15)
    assert 0 < t2.kappa < 1  # nozzle supplies the rest of the nose-down moment
    _assert_is_trim(t2)


def test_trim_with_flight_path_angle_and_uncertainty():
    t = trim(NOMINAL_V, NOMINAL_H, math.radians(1.0), 0.4, uncertainty=[0.745, 1.12, 1.15, 0.475, 0.925])
    assert t.theta == pytest.approx(t.alpha + math.radians(1.0))
    assert t.beta > trim(NOMINAL_V, NOMINAL_H).beta  # climbing and more drag need more thrust
    _assert_is_trim(t)


@pytest.mark.parametrize("V, h, gamma_deg, kappa", [(4000.0, 30000.0, -1.5, 0.25), (5500.0, 40000.0, 2.0, 0.8),
                                                    (3000.0, 25000.0, -3.0, 1.0)])
def test_climbing_and_descending_trims_meet_the_kappa_split(V, h, gamma_deg, kappa):
    t = trim(V, h, math.radians(gamma_deg), kappa)
    assert t.residual <= RESIDUAL_TOLERANCE
    nozzle = t.thrust * VehicleParams().nozzle_arm * math.sin(t.phi)
    assert nozzle == pytest.approx(kappa * t.control_moment, rel=1e-12)
    _assert_is_trim(t)


@pytest.mark.parametrize("kwargs, reason", [
    (dict(V=2000.0, h=45000.0), "throttle"),
    (dict(params=VehicleParams(elevator_limit=math.radians(0.2))), "elevator_limit"),
    (dict(kappa=1.0, params=VehicleParams(nozzle_limit=math.radians(1.0))), "nozzle_limit"),
    (dict(kappa=1.0, params=VehicleParams(nozzle_arm=0.01)), "nozzle_authority"),
])
def test_infeasible_requests_name_their_cause(kwargs, reason):
    args = dict(V=NOMINAL_V, h=NOMINAL_H)
    args.update(kwargs)
    with pytest.raises(TrimInfeasibleError) as err:
        trim(**args)
    assert err.value.reason == reason


@pytest.mark.parametrize("kwargs, name", [
    (dict(h=-1.0), "h"), (dict(V=float("nan")), "V"), (dict(V=0.0), "V"), (dict(V=-5.0), "V"), (dict(kappa=1.2), "kappa"), (dict(kappa=-0.1), "kappa"),
    (dict(fix_elevator=1.0), "fix_elevator"), (dict(gamma=2.0), "gamma"),
    (dict(uncertainty=[1, 1, float("nan"), 1, 1]), "uncertainty"),
])
def test_bad_input_names_the_parameter_and_range(kwargs, name):
    args = dict(V=NOMINAL_V, h=NOMINAL_H)
    args.update(kwargs)
    with pytest.raises(InputRangeError, match=name):
        trim(**args)


def test_both_fixed_deflections_is_an_error():
    with pytest.raises(InputRangeError, match="at most one"):
        trim(NOMINAL_V, NOMINAL_H, fix_elevator=0.0, fix_nozzle=0.0)


def test_warm_started_sweep_matches_cold_starts():
    conds = [(V, NOMINAL_H) for V in np.linspace(4000, 5500, 7)]
    warm = trim_sweep(conds, kappa=0.5)
    for (V, h), w in zip(conds, warm):
        cold = trim(V, h, 0.0, 0.5)
        np.testing.assert_allclose(w.unknowns, cold.unknowns, rtol=1e-9, atol=1e-13)


def test_sweep_warm_starts_from_the_previous_point():
    first, again = trim_sweep([(NOMINAL_V, NOMINAL_H)] * 2, kappa=0.5)
    assert first.iterations >= 2 and again.iterations <= 1  # started on the answer
    assert trim(NOMINAL_V, NOMINAL_H, 0.0, 0.5, initial_guess=first.unknowns).iterations <= 1


def test_sweep_reports_failures_in_place():
    out = trim_sweep([(NOMINAL_V, NOMINAL_H), (1500.0, 50000.0), (NOMINAL_V, 30000.0)])
    assert isinstance(out[1], TrimInfeasibleError) and out[1].reason == "throttle"
    assert out[2].residual <= RESIDUAL_TOLERANCE


@settings(max_examples=40)
@given(V=st.floats(1500, 8000), h=st.floats(15000, 70000), gamma_deg=st.floats(-3, 3), kappa=st.floats(0, 1))
def test_trim_is_right_or_refuses(V, h, gamma_deg, kappa):
    """Never a silently wrong answer: a returned trim satisfies the equations and the limits."""
    try:
        t = trim(V, h, math.radians(gamma_deg), kappa)
    except TrimInfeasibleError as err:
        assert err.reason in TrimInfeasibleError.REASONS and str(err)
        return
    P = VehicleParams()
    assert t.residual <= RESIDUAL_TOLERANCE
    assert P.throttle_min <= t.beta <= P.throttle_max
    assert abs(t.delta_e) <= P.elevator_limit and abs(t.phi) <= P.nozzle_limit
    _assert_is_trim(t, rel=1e-8)


def test_trim_map_marks_reasons_and_matches_pointwise_trim():
    V = np.linspace(2000, 6000, 5)
    h = np.linspace(25000, 50000, 4)
    m = trim_map(V, h, kappa=0.3)
    assert m.status.shape == (4, 5)
    assert (m.status == 0).any() and (m.status == 1).any()  # some trimmed, some throttle-limited
    i, j = np.argwhere(m.status == 0)[0]
    assert m.values["alpha"][i, j] == pytest.approx(trim(V[j], h[i], 0.0, 0.3).alpha, rel=1e-9)
    assert np.isnan(m.values["alpha"][m.status != 0]).all()
    assert all("throttle" in msg for msg in m.messages.values())


def test_constants_that_fold_the_equations_to_zero_are_an_input_error(capsys):
    """A sea-level density of 5e-324 kg/m^3 is inside its range, but CasADi folds 0.5 rho to zero: the
    trim equations no longer depend on the unknowns (found by the CLI fuzz: an internal error before)."""
    from hsv_casadi.cli import main
    from hsv_casadi.core.errors import InputRangeError
    from hsv_casadi.core.params import VehicleParams
    from trim import trim as trim_at
    with pytest.raises(InputRangeError, match="do not depend on every unknown"):
        trim_at(4590.28, 33528.0, params=VehicleParams(sea_level_density=5e-324))
    assert main(["linearize", "--set", "sea_level_density=5e-324"]) == 2
    err = capsys.readouterr().err
    assert "do not depend on every unknown" in err and len(err.splitlines()) == 1


def test_a_denormal_mass_is_one_line_without_casadis_evaluation_warnings(capsys):
    """A non-finite Jacobian inside the Newton iterations is a failed trim, not warnings on stderr (found by the fuzz)."""
    from hsv_casadi.cli import main
    assert main(["linearize", "--set", "mass=5e-324"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "trim did not converge" in err


def test_a_trim_map_row_starts_from_the_end_of_the_row_below_and_each_point_from_its_neighbour(monkeypatch):
    """The serpentine warm start the trim map documents: a row's first point from the row below's last (the same
    column), every other point from the point before it in the sweep."""
    import importlib

    tm = importlib.import_module("trim.trim_map")
    real, calls = tm.trim, []

    def recording(V, h, gamma, kappa, **kw):
        point = real(V, h, gamma, kappa, **kw)
        calls.append((V, h, kw["initial_guess"], point.unknowns))
        return point

    monkeypatch.setattr(tm, "trim", recording)
    V, h = [4400.0, 4600.0, 4800.0], [30000.0, 32000.0, 34000.0]
    progress = []
    result = tm.trim_map(V, h, progress=lambda done, total: progress.append((done, total)))
    assert (result.status == 0).all() and len(calls) == 9
    assert progress == [(k, 9) for k in range(1, 10)]  # one tick per point, ending at the total
    assert [(c[0], c[1]) for c in calls] == [(v, hh) for i, hh in enumerate(h) for v in (V if i % 2 == 0 else V[::-1])]
    assert calls[0][2] is None
    for k in range(1, 9):
        np.testing.assert_array_equal(calls[k][2], calls[k - 1][3])  # the previous point in the sweep
    for k in (3, 6):  # first of rows 1 and 2: the row below's last point, which sits in the same column
        assert calls[k][0] == calls[k - 1][0]
