"""The sampled closed loop of every loop at a trim (control/loop_analysis.closed_loop) and its row in
``hsv l1-check --corners``: the poles against the Jacobian of the generated closed-loop step, the check
against a flight of the same vehicle, and l1-scheduled's pitch filter reaching the controller and the check."""
import dataclasses

import casadi as ca
import numpy as np
import pytest

from hsv_casadi.control.closed_loop_function import closed_loop_function
from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.design import D_theta, pitch_loop
from hsv_casadi.control.l1_check import G_theta, l1_condition, loop_condition, pitch_loop_check
from hsv_casadi.control.loop_analysis import build, closed_loop
from hsv_casadi.control.scheduled import ScheduleSettings, build_scheduled_controller
from hsv_casadi.control.scheduled_check import scheduled_check, summarize
from hsv_casadi.core.l1_norm import l1_norm
from sims.uncertainty import corners
from trim import trim

#: l1-scheduled with the paper's pitch loop (D_theta at 6 rad/s, k_theta = 3): the design before its pitch filter,
#: with the flight-path loop it had then (the paper's D_gamma pole pair, k_gamma x 1.4).
PAPER_PITCH = ScheduleSettings(pitch_omega_c=6.0, pitch_gain_factor=1.0, pitch_reference_speed=1.0,
                               flight_path_pole_speed=1.0, gain_factor=1.4)
CORNER_22 = corners()[22]  # eps_CL_alpha 1.255, eps_CD 0.88, eps_CM_alpha 1.15, eps_CM_q 1.525, eps_CM_de 0.925


@pytest.fixture(scope="module")
def corner_trim():
    return trim(5250.0, 28000.0, 0.0, 0.0, uncertainty=CORNER_22)


def _dominant(z):
    z = np.asarray(z)
    z = z[np.abs(z - 1.0) > 1e-9]
    return z[np.argmax(np.abs(z))]


@pytest.mark.parametrize("schedule", [PAPER_PITCH, ScheduleSettings()], ids=["paper-pitch", "shipped"])
def test_closed_loop_poles_are_those_of_the_generated_closed_loop_steps_jacobian(corner_trim, schedule):
    """Oracle: d(X_next)/dX of closed_loop_function (the simulation's step, RK4 plant, the corner's multipliers as
    its parameters) at the controller's own rest state, checked to be at rest."""
    pt = corner_trim
    ctrl = build("l1-scheduled", pt, kind_settings=schedule)
    F = closed_loop_function(ctrl)
    X = ca.SX.sym("X", F.size1_in(0))
    w = np.r_[pt.V, pt.gamma, pt.kappa, pt.p]
    X0 = np.r_[pt.x, ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)]
    assert np.abs(np.asarray(F(X0, w)[0]).ravel() - X0).max() < 1e-9  # at rest: the oracle linearizes there
    J = np.asarray(ca.Function("J", [X], [ca.jacobian(F(X, w)[0], X)])(X0))
    cl = closed_loop("l1-scheduled", pt, kind_settings=schedule)
    assert cl.status == "ok"
    # RK4 against the exact zero-order hold: O((lambda dt)^5); the dominant poles are simple
    assert _dominant(cl.poles) == pytest.approx(_dominant(np.linalg.eigvals(J)), abs=1e-8)
    zeta, s = cl.least_damped()
    if schedule is PAPER_PITCH:  # measured: s = +0.404 + 1.248j 1/s
        assert zeta < 0 and 0.3 < s.real < 0.5 and 1.1 < abs(s.imag) < 1.4 and abs(_dominant(cl.poles)) > 1.0
    else:
        assert zeta > 0 and abs(_dominant(cl.poles)) < 1.0


def test_the_least_damped_pole_ignores_neutral_poles_and_reads_the_damping_ratio():
    from hsv_casadi.control.loop_analysis import ClosedLoop
    dt = 1e-3
    s = np.array([-0.3 + 1.0j, -0.3 - 1.0j, -2.0, 5e-7])  # the last is within the neutral tolerance of z = 1
    cl = ClosedLoop("l1", dt, np.exp(s * dt))
    zeta, pole = cl.least_damped()
    assert zeta == pytest.approx(0.3 / abs(-0.3 + 1.0j), rel=1e-9)
    assert pole.real == pytest.approx(-0.3, rel=1e-9) and abs(pole.imag) == pytest.approx(1.0, rel=1e-9)
    assert ClosedLoop("l1", dt, np.exp(np.array([0.01 + 0j]) * dt)).least_damped()[0] == pytest.approx(-1.0)
    # only neutral and dead-beat poles: nothing to be damped, (1, 0); a loop not represented has no poles to read
    assert ClosedLoop("l1", dt, np.array([1.0, 1.0 + 2e-10, 0.0])).least_damped() == (1.0, 0j)
    with pytest.raises(ValueError, match="no poles: not representable"):
        ClosedLoop("l1", dt, np.zeros(0), status="not representable").least_damped()


def test_the_corner_check_fails_the_paper_pitch_loop_at_the_corners_that_diverge_and_passes_the_shipped_design():
    old = scheduled_check(schedule=PAPER_PITCH, points=[(5250.0, 28000.0)], corners=True)
    new = scheduled_check(schedule=ScheduleSettings(), points=[(5250.0, 28000.0)], corners=True)
    failing = {r.corner for r in old if r.name.startswith("closed loop at the Table 1 corners") and r.margin <= 0}
    # measured: the 12 corners with eps_CL_alpha = 1.255 and eps_CM_alpha = 1.15 (and 4, 6, 12, 14), among them the
    # four that diverge on envelope-sweep
    assert {20, 22, 28, 30} <= failing and all(corners()[k][2] == 1.15 for k in failing)
    assert not summarize(old)["passed"] and summarize(old)["smallest"].startswith("closed loop")
    closed_new = [r for r in new if r.name.startswith("closed loop")]
    assert len(closed_new) == 33 and all(r.margin > 0 for r in closed_new)  # the nominal and 32 corners
    assert summarize(new)["passed"]


def test_the_corner_that_the_check_fails_diverges_in_flight_and_the_shipped_design_holds_it():
    """Oracle for the check: corner 22 trimmed level at 5250 m/s / 28 km, held there (no steps), flown by the
    generated closed loop at kappa = 0.2 (the check trims at 0); the paper-pitch design's 1.28 rad/s mode grows at 0.42 1/s."""
    from sims.scenarios import simulate_scenario
    from sims.study import Study
    study = Study.from_scenario("envelope-sweep")
    sc = dataclasses.replace(study.scenario, duration=60.0, altitude=28000.0,
                             reference=dataclasses.replace(study.scenario.reference, V0=5250.0, V_step_times=(),
                                                           V_step_sizes=(), gamma_step_times=(), gamma_step_sizes=()),
                             runs=study.scenario.runs[:1])
    out = {}
    for label, schedule in (("paper-pitch", PAPER_PITCH), ("shipped", ScheduleSettings())):
        o = dataclasses.replace(study.options, uncertainty_corner=22, start="uncertain-trim", kind_settings=schedule,
                                backend="vm" if schedule is PAPER_PITCH else study.options.backend)
        out[label] = simulate_scenario(sc, o).metrics[0]
    assert out["paper-pitch"]["status"] == "diverged"
    assert out["shipped"]["status"] == "ok" and out["shipped"]["max_abs_gamma_error_deg"] < 0.01


def test_l1_scheduled_builds_its_pitch_filter_and_the_check_reads_the_loop_as_built():
    schedule = ScheduleSettings()
    ctrl = build_scheduled_controller(ControllerSettings(), schedule=schedule)
    pitch = ctrl.settings.pitch
    assert pitch.feedback_gain == pytest.approx(pitch_loop().feedback_gain * schedule.pitch_gain_factor)  # 12
    num, den = D_theta(schedule.pitch_omega_c)
    assert np.allclose(pitch.D_num, num, rtol=1e-15) and np.allclose(pitch.D_den, den, rtol=1e-15)
    # the reference model (13) twice as fast at the same damping, sigma_hat's bounds x 4
    assert np.array(pitch.A_m) == pytest.approx(np.array([[0.0, 1.0], [-1.3 * 4.0, -1.8 * 2.0]]), rel=1e-15)
    assert pitch.bounds.sigma == pytest.approx((-4.0, 4.0)) and pitch.bounds.chi == pitch_loop().bounds.chi
    # ||G_theta|| of the loop as built equals eq. (19) at (e1, e2, k, omega_c) = (-5.2, -3.6, 12, 24): 0.14837
    # (the paper's 0.48635)
    g = loop_condition(pitch).g_norm
    assert g == pytest.approx(l1_condition(e1=-5.2, e2=-3.6, k=12.0, omega_c=24.0).g_norm, rel=1e-12)
    assert g == pytest.approx(0.14837, abs=1e-5)
    rows = scheduled_check(schedule=schedule, points=[(4590.28, 33528.0)])
    pitch_row = next(r for r in rows if r.name.startswith("pitch (18)"))
    assert pitch_row.value == pytest.approx(g * 1.9, rel=1e-12)


def test_the_scheduled_pitch_loop_is_built_from_the_studys_own_pitch_loop():
    """A study's own pitch reference model, k_theta and sigma bounds are scaled, not replaced by the paper's."""
    from hsv_casadi.control.design import EstimateBounds
    from hsv_casadi.control.scheduled import scheduled_loop_settings
    own = dataclasses.replace(pitch_loop(), A_m=((0.0, 1.0), (-2.0, -2.5)), feedback_gain=2.0,
                              bounds=EstimateBounds(omega=(0.5, 2.0), chi=(-1.5, 1.5), sigma=(-0.5, 0.75)))
    schedule = ScheduleSettings(pitch_reference_speed=1.5, pitch_gain_factor=3.0, pitch_omega_c=18.0)
    pitch = scheduled_loop_settings(dataclasses.replace(ControllerSettings(), pitch=own), schedule).pitch
    assert np.array(pitch.A_m) == pytest.approx(np.array([[0.0, 1.0], [-2.0 * 2.25, -2.5 * 1.5]]), rel=1e-15)
    assert pitch.feedback_gain == pytest.approx(6.0) and pitch.bounds.sigma == pytest.approx((-0.5 * 2.25, 0.75 * 2.25))
    assert pitch.bounds.chi == (-1.5, 1.5) and pitch.bounds.omega == (0.5, 2.0)
    assert np.allclose(pitch.D_den, D_theta(18.0)[1], rtol=1e-15)


def test_the_l1_check_of_a_study_reads_its_pitch_filter():
    """pitch_loop_check uses the study's D_theta, not eq. (20) at the paper's 6 rad/s."""
    num, den = D_theta(12.0)
    loop = dataclasses.replace(pitch_loop(), feedback_gain=6.0, D_num=tuple(num), D_den=tuple(den))
    settings = dataclasses.replace(ControllerSettings(), pitch=loop)
    doc = pitch_loop_check(settings=settings)["document"]
    A = np.array(loop.A_m)
    assert doc["G_theta_L1_norm"] == pytest.approx(l1_norm(*G_theta(A[1, 0], A[1, 1], 6.0, 12.0)), rel=1e-12)
    assert doc["G_theta_L1_norm"] < 0.35  # measured 0.2967 (the paper's loop: 0.4864)


def test_the_closed_loop_row_is_the_closed_loop_of_the_checked_design():
    """The nominal row's value is closed_loop(...).least_damped() of the schedule given (not the shipped one, and
    not the controller's already-scaled settings)."""
    schedule = ScheduleSettings(pitch_omega_c=18.0, pitch_gain_factor=3.0, pitch_reference_speed=1.5)
    rows = scheduled_check(schedule=schedule, points=[(4590.28, 33528.0)])
    row = next(r for r in rows if r.name == "closed loop: least damping ratio")
    expected = closed_loop("l1-scheduled", trim(4590.28, 33528.0), kind_settings=schedule).least_damped()
    assert row.value == pytest.approx(expected[0], rel=1e-12) and row.margin == row.value
    shipped = closed_loop("l1-scheduled", trim(4590.28, 33528.0)).least_damped()[0]
    assert abs(shipped - expected[0]) > 1e-4  # measured 0.0094 (shipped) against 0.0047 (this schedule)


def test_a_closed_loop_not_represented_has_no_damping_and_a_non_paper_pitch_structure_is_refused():
    from hsv_casadi.control.loop_analysis import ClosedLoop
    from hsv_casadi.core.errors import InputRangeError
    with pytest.raises(ValueError, match="no poles"):
        ClosedLoop("l1", 1e-3, np.zeros(0, complex), "not representable: x").least_damped()
    with pytest.raises(InputRangeError, match="b = \\[0, 1\\]"):
        loop_condition(dataclasses.replace(pitch_loop(), b=(0.0, 2.0)))


def test_at_kappa_above_zero_each_corner_is_trimmed_where_the_controller_rests_and_its_closed_loop_checked():
    """The controller splits the moment with the nominal elevator power: at the corner's trim at the command kappa it
    has no rest state; at kappa / (kappa + eps_CM_delta_e (1 - kappa)) it has, and the row checks it there."""
    from hsv_casadi.control.loop_analysis import NO_REST_STATE
    from hsv_casadi.control.scheduled_check import UNREPRESENTED_CLOSED_LOOP, resting_share
    c = corners()[22]
    assert resting_share(0.2, c) == pytest.approx(0.2 / (0.2 + 0.925 * 0.8), rel=1e-15) and resting_share(0.0, c) == 0
    plain = trim(5000.0, 33528.0, 0.0, 0.2, uncertainty=c)
    assert closed_loop("l1-scheduled", plain).status.startswith(NO_REST_STATE)
    resting = dataclasses.replace(trim(5000.0, 33528.0, 0.0, resting_share(0.2, c), uncertainty=c), kappa=0.2)
    assert closed_loop("l1-scheduled", resting).status == "ok"
    rows = scheduled_check(points=[(5000.0, 33528.0)], corners=True, kappa=0.2)
    assert not any(r.name == UNREPRESENTED_CLOSED_LOOP for r in rows)
    checked = [r for r in rows if r.name.startswith("closed loop at the Table 1 corners")]
    assert sorted(r.corner for r in checked) == list(range(32)) and all(r.margin > 0 for r in checked)
    assert summarize(rows)["passed"] and summarize(rows)["closed_loop_without_rest"] == 0
