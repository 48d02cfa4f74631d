"""The velocity loop's and the flight-path input's schedules of l1-scheduled and the envelope check's grid options."""
import json

import casadi as ca
import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.control.scheduled import DESIGN_H, DESIGN_V, ScheduleSettings, build_scheduled_controller
from hsv_casadi.control.scheduled_check import scheduled_check, summarize
from hsv_casadi.core.effectiveness import dynamic_pressure
from hsv_casadi.core.model import vehicle_model
from trim import trim
from trim.trim_map import trim_map

B_V, OMEGA_BOUNDS = 0.3, (5.0, 100.0)  # eq. (28) and the velocity loop's omega_hat set (control/design.py)
# Points on both thrust branches: the paper's trim (beta 0.18), a cruise off the grid's speed, the
# throttle-rich corner of the default check grid (beta 1.23) and the densest grid altitude (beta 0.15).
POINTS = [(DESIGN_V, DESIGN_H), (5000.0, 31000.0), (5250.0, 50000.0), (4500.0, 24500.0)]


@pytest.fixture(scope="module")
def ctrl():
    return build_scheduled_controller()


def _loop_gain_by_jacobian(ctrl, V, h, corner=None):
    """Independent oracle: d V_dot / d u of the plant fed beta = throttle(q_bar, u), by casadi.jacobian.

    The plant's throttle state is set to the map's output and differentiated through the whole model
    (eq. (1)), at the loop input u that reproduces the trim throttle; over b_V that is the loop's real
    input gain in its own units.
    """
    model = vehicle_model()
    p = trim(V, h, 0.0, 0.0) if corner is None else trim(V, h, 0.0, 0.0, uncertainty=corner)
    q = float(dynamic_pressure(V, h, ctrl.params))
    vs = ctrl.velocity_schedule
    u = ca.SX.sym("u")
    x = ca.vertcat(ca.DM(p.x[:5]), vs.throttle(q, u), ca.DM(p.x[6:]))
    mult = np.ones(5) if corner is None else np.asarray(corner, float)
    V_dot = model.dynamics(x, ca.DM(p.u), ca.DM(mult))[0]
    dVdu = ca.Function("dVdu", [u], [ca.jacobian(V_dot, u)])
    u_trim = float(vs.loop_input(q, p.beta))
    assert float(vs.throttle(q, u_trim)) == pytest.approx(p.beta, rel=1e-12)
    return float(dVdu(u_trim)) / B_V, p


@pytest.mark.parametrize("V,h", POINTS)
def test_velocity_margin_equals_an_independent_jacobian(ctrl, V, h):
    omega, _ = _loop_gain_by_jacobian(ctrl, V, h)
    assert omega == pytest.approx(27.73, rel=2.5e-2)  # measured 27.67-27.74 over these points: the spline's residual
    rows = [r for r in scheduled_check(speeds=[V], altitudes=[h]) if r.name == "velocity omega in omega_hat bounds"]
    margin = min(omega - OMEGA_BOUNDS[0], OMEGA_BOUNDS[1] - omega) / (OMEGA_BOUNDS[1] - OMEGA_BOUNDS[0])
    assert len(rows) == 1 and rows[0].value == pytest.approx(omega, rel=1e-9)
    assert rows[0].margin == pytest.approx(margin, rel=1e-9)


def test_velocity_margin_at_a_table_1_corner_equals_an_independent_jacobian(ctrl):
    corner = (1.255, 1.12, 0.85, 0.475, 0.925)  # corner 24 (itertools.product order): drag high, throttle higher
    omega, p = _loop_gain_by_jacobian(ctrl, 5250.0, 48000.0, corner)
    rows = [r for r in scheduled_check(speeds=[5250.0], altitudes=[48000.0], corners=True)
            if r.name == "velocity omega at the Table 1 corners in omega_hat bounds" and r.corner == 24]
    assert len(rows) == 1 and rows[0].value == pytest.approx(omega, rel=1e-9)


def test_throttle_map_is_the_identity_at_the_paper_trim_and_inverts_on_both_branches(ctrl):
    vs = ctrl.velocity_schedule
    q0 = float(dynamic_pressure(DESIGN_V, DESIGN_H, ctrl.params))
    for beta in (0.0, 0.176, 0.5, 0.99):
        assert float(vs.throttle(q0, beta)) == pytest.approx(beta, rel=1e-12, abs=1e-15)
    rng = np.random.default_rng(3)
    for q, beta in zip(rng.uniform(1.5e4, 6e5, 40), rng.uniform(0.0, 2.0, 40)):
        u = float(vs.loop_input(q, beta))
        assert float(vs.throttle(q, u)) == pytest.approx(beta, rel=1e-12, abs=1e-14)
    assert vs.omega_design == pytest.approx(8.3199455 / B_V, rel=1e-3)  # dV_dot/dbeta at the paper's trim, 8.320


@pytest.mark.parametrize("V,h", [(5250.0, 50000.0), (4840.0, 26000.0), (5400.0, 24000.0)])
def test_the_step_commands_the_trim_throttle_and_stays_at_rest_off_the_design_trim(ctrl, V, h):
    """At rest on a trim where u != beta (rich branch, high q_bar): the first command is the trim throttle and
    the velocity and flight-path loops' predictors, estimates and D(s) states do not move (a wrong q_bar or
    swapped map arguments in the step, or laws fed beta or theta_c instead of the loop's input, would move
    them).  At 5400 m/s / 24 km the flight-path gain Z_alpha / b_gamma (6.3) lies outside omega_hat's set
    [0.1, 5]: initial_state (which refuses an estimate outside its set) passes only in the loop's units."""
    p = trim(V, h, 0.0, 0.2)
    c0 = ctrl.initial_state(p.x, p.u, 0.2, V, 0.0)
    c1, u, aux = ctrl.step(c0, p.x, V, 0.0, 0.2)
    assert float(u[0]) == pytest.approx(p.beta, rel=1e-9)
    assert float(aux[4]) == pytest.approx(p.alpha, rel=1e-9)  # theta_c: the trim pitch
    for loop in ("velocity", "flight_path"):
        sl = ctrl.layout[loop]
        moved = np.abs(np.asarray(c1).ravel()[sl] - c0[sl])
        assert moved.max() < 1e-9, loop  # measured 0 to 4e-15


def test_velocity_schedule_off_keeps_the_papers_velocity_loop(ctrl):
    off = build_scheduled_controller(schedule=ScheduleSettings(velocity_schedule=False))
    p = trim(5250.0, 50000.0, 0.0, 0.0)
    c_on = np.asarray(ctrl.init(p.x, p.u, 0.0, 5250.0, 0.0)).ravel()
    c_off = np.asarray(off.init(p.x, p.u, 0.0, 5250.0, 0.0)).ravel()  # initial_state refuses it: outside [5, 100]
    on_w, off_w = c_on[ctrl.layout["velocity.omega"]][0], c_off[off.layout["velocity.omega"]][0]
    assert off_w == pytest.approx(0.4898, rel=1e-3) and on_w == pytest.approx(27.73, rel=2e-3)


def test_l1_check_exits_0_on_its_default_grid_and_names_the_smallest_margin(capsys):
    assert main(["l1-check", "--controller", "l1-scheduled", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["passed"] and doc["points"] == 43
    smallest = doc["checks"][doc["smallest"]]
    assert doc["smallest_margin"] == min(c["margin"] for c in doc["checks"].values()) == smallest["margin"] > 0
    assert doc["smallest_at"]["V_mps"] == smallest["V_mps"]


def test_l1_check_on_a_trim_map_checks_its_trimmable_points_and_every_corner(tmp_path, capsys):
    tmap = trim_map([4840.0, 5250.0], [33000.0, 56000.0])  # 56 km is beyond the throttle limit at both speeds
    tmap.save(tmp_path)
    assert int(np.sum(tmap.status == 0)) == 2
    assert main(["l1-check", "--controller", "l1-scheduled", "--grid", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["points"] == 2 and doc["corner_trims"] + doc["untrimmable_corners"] == 64
    assert "velocity omega at the Table 1 corners in omega_hat bounds" in doc["checks"]
    rows = scheduled_check(points=[(4840.0, 33000.0)], corners=True)
    assert {r.corner for r in rows if r.corner is not None} == set(range(32))


@pytest.mark.parametrize("argv,word", [
    (["--grid", "/nonexistent/trim_map.json"], "--grid"),
    (["--grid", "/nonexistent", "--V-min", "4600"], "--grid"),
])
def test_bad_grid_is_one_line_exit_2(argv, word, capsys):
    assert main(["l1-check", "--controller", "l1-scheduled", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert word in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_summary_of_untrimmable_corners_is_a_count_not_a_failure():
    rows = scheduled_check(speeds=[4500.0], altitudes=[46000.0], corners=True)  # nominal beta 0.96: near the limit
    s = summarize(rows)
    assert s["untrimmable_corners"] > 0 and s["corner_trims"] + s["untrimmable_corners"] == 32


def test_flight_path_gain_at_a_table_1_corner_equals_an_independent_jacobian(ctrl):
    """The corner row's flight-path omega: d gamma_dot / d alpha of the uncertain vehicle trimmed at the corner, by
    casadi.jacobian of the whole model (eq. (1)), over b_gamma, in the laws' units (times the gain scale)."""
    V, h, corner = 5250.0, 48000.0, (1.255, 1.12, 0.85, 0.475, 0.925)  # corner 24, as above
    p = trim(V, h, 0.0, 0.0, uncertainty=corner)
    x = ca.SX.sym("x", len(p.x))
    gamma_dot = vehicle_model().dynamics(x, ca.DM(p.u), ca.DM(np.asarray(corner, float)))[3]
    dgamma_dot_dalpha = float(ca.Function("J", [x], [ca.jacobian(gamma_dot, x)[2]])(ca.DM(p.x)))
    q = float(dynamic_pressure(V, h, ctrl.params))
    expected = dgamma_dot_dalpha / float(ctrl.settings.flight_path.b[0]) * float(ctrl.schedule.gain_scale(V, q))
    rows = [r for r in scheduled_check(speeds=[V], altitudes=[h], corners=True)
            if r.name == "flight path omega at the Table 1 corners in omega_hat bounds" and r.corner == 24]
    assert len(rows) == 1 and rows[0].value == pytest.approx(expected, rel=1e-9)


def test_l1_check_refuses_a_grid_above_the_point_limit_before_any_trim(capsys):
    from hsv_casadi.control.envelope_grid import MAX_ENVELOPE_POINTS

    assert main(["l1-check", "--controller", "l1-scheduled", "--V-min", "1000", "--V-max", "10000", "--h-min", "2000",
                 "--h-max", "100000", "--corners"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"a grid of 37 x 50 = 1850 points (steps 250 m/s, 2000 m) is above the "
                                             f"limit of {MAX_ENVELOPE_POINTS}")
