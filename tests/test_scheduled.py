"""The l1-scheduled design (hsv_casadi/control/scheduled.py) and the options of issue 10."""
import dataclasses
import subprocess
import math

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.cli.flags import parse_timescale
from hsv_casadi.core.errors import UsageError
from hsv_casadi.core.linearize import jacobian_function
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.control.scheduled import DESIGN_H, DESIGN_V, ScheduleSettings, build_scheduled_controller, flight_path_schedule
from sims.scenarios import SCENARIOS, SimulationOptions, simulate_scenario
from sims.uncertainty import UncertaintySettings, sample_uncertainty
from trim import trim

from tests.ctools import largest_relative_difference, require


@pytest.fixture(scope="module")
def schedule():
    return flight_path_schedule()


def _Z_alpha(V, h):
    p = trim(V, h, 0.0, 0.0)
    return float(np.array(jacobian_function(vehicle_model())(p.x, p.u, np.ones(5))[0])[3, 2]), p.dynamic_pressure


def test_schedule_is_one_at_the_design_trim_and_matches_trims_off_the_grid(schedule):
    Za0, q0 = _Z_alpha(DESIGN_V, DESIGN_H)
    assert float(schedule.gain_scale(DESIGN_V, q0)) == pytest.approx(1.0, abs=1e-12)
    assert schedule.omega_design == pytest.approx(Za0 / 0.03, rel=5e-3)  # grid at 4840 m/s, evaluated at 4590
    for V, h in ((4700.0, 37500.0), (5090.0, 44300.0), (4590.28, 45500.0)):  # not grid points
        Za, q = _Z_alpha(V, h)
        assert float(schedule.omega(V, q)) == pytest.approx(Za / 0.03, rel=1.5e-2)
        assert float(schedule.gain_scale(V, q)) == pytest.approx(Za0 / Za, rel=2e-2)


def test_schedule_is_continuous_and_monotone_in_qbar(schedule):
    q = np.geomspace(schedule.qbar_range[0] * 0.5, schedule.qbar_range[1] * 2, 2000)
    k = np.array([float(schedule.gain_scale(4840.0, x)) for x in q])
    w = np.array([float(schedule.omega(4840.0, x)) for x in q])
    assert np.all(np.diff(w) > 0) and np.all(np.diff(k) < 0)  # less q_bar, less lift slope, more gain
    assert np.max(np.abs(np.diff(np.log(k)))) < 2 * np.max(np.diff(np.log(q)))  # no jump, also past the grid ends
    # the real input gain is ~ proportional to q_bar: the scale follows q_bar0 / q_bar within a few per cent
    q0 = 0.5 * 1.2266 * math.exp(-DESIGN_H / 7315.2) * DESIGN_V**2
    assert k[np.searchsorted(q, 18e3)] == pytest.approx(q0 / 18e3 * 4840.0 / DESIGN_V, rel=0.05)


def _short(kind, **kw):
    sc = dataclasses.replace(SCENARIOS["paper-case2"], duration=kw.pop("duration", 200.0))
    return simulate_scenario(sc, SimulationOptions(controller_kind=kind, **kw), progress=False).metrics[0]


def test_each_part_of_the_design_changes_the_run():
    full = _short("l1-scheduled", nominal=True)
    paper = _short("l1", nominal=True)
    no_ff = _short("l1-scheduled", nominal=True, kind_settings=ScheduleSettings(gamma_feedforward=False))
    # the feedforward is what removes the paper design's lag floor on the first step
    assert full["max_abs_gamma_error_deg"] < 0.5 * paper["max_abs_gamma_error_deg"]
    assert no_ff["max_abs_gamma_error_deg"] > 2 * full["max_abs_gamma_error_deg"]


def test_l1_scheduled_at_the_design_trim_starts_at_rest():
    ctrl = build_scheduled_controller()
    p = trim(DESIGN_V, DESIGN_H, 0.0, 0.2)
    c0 = ctrl.initial_state(p.x, p.u, 0.2, DESIGN_V, 0.0)
    _, u, aux = ctrl.step(c0, p.x, DESIGN_V, 0.0, 0.2)
    np.testing.assert_allclose(np.asarray(u).ravel()[0], p.u[0], rtol=1e-9)
    theta_c = float(aux[4])
    assert theta_c == pytest.approx(p.alpha, rel=1e-9)


def test_l1_scheduled_compiled_matches_vm():
    a = _short("l1-scheduled", duration=30.0, seed=3, backend="compiled")
    b = _short("l1-scheduled", duration=30.0, seed=3, backend="vm")
    for k in ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "rms_gamma_error_deg"):
        assert a[k] == pytest.approx(b[k], rel=1e-9)


def test_uncertain_trim_start_removes_the_corner_start_transient():
    nominal_start = _short("l1", duration=60.0, uncertainty_corner=20)
    trimmed = _short("l1", duration=60.0, uncertainty_corner=20, start="uncertain-trim")
    assert trimmed["max_abs_gamma_error_deg"] < 0.2 * nominal_start["max_abs_gamma_error_deg"]


def test_constant_timescale_holds_the_start_of_the_same_seed():
    t, const = sample_uncertainty(50.0, 0.1, 7, UncertaintySettings(correlation_time=math.inf))
    _, slow = sample_uncertainty(50.0, 0.1, 7, UncertaintySettings(correlation_time=100.0))
    assert np.all(const == const[0])
    np.testing.assert_allclose(const[0], slow[0], rtol=1e-12)
    assert not np.all(slow == slow[0])


def test_paper_readings_are_reported_and_consistent():
    m = _short("l1", nominal=True, duration=800.0)
    assert m["gamma_error_pct_of_step"] == pytest.approx(5.1, abs=0.15)  # today's reading, unchanged
    # over the peak |gamma_r| = 0.8 deg the same error is 1.1 / 0.8 times larger (20 Hz samples)
    assert m["gamma_error_pct_of_peak_reference"] == pytest.approx(m["gamma_error_pct_of_step"] * 1.1 / 0.8, rel=0.02)
    assert 0 < m["after_transients_gamma_error_pct_of_step"] < m["gamma_error_pct_of_step"]
    assert 0 < m["gamma_error_rms_pct_of_reference_rms"] < 100


@pytest.mark.parametrize("argv, word", [
    (["simulate", "--uncertainty-timescale", "-3", "--no-plots"], "--uncertainty-timescale"),
    (["simulate", "--uncertainty-timescale", "often", "--no-plots"], "--uncertainty-timescale"),
    (["montecarlo", "--runs", "1", "--uncertainty-timescale", "0"], "--uncertainty-timescale"),
    (["l1-check", "--controller", "l1-scheduled", "--V-min", "-1"], "--V-min"),
])
def test_bad_new_options_are_one_line_exit_2(argv, word, capsys, tmp_path):
    assert main(argv + (["--out", str(tmp_path)] if argv[0] != "l1-check" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]


def test_bad_start_is_rejected():
    with pytest.raises(ValueError, match="start"):
        SimulationOptions(start="warm")
    assert parse_timescale("constant") == math.inf and parse_timescale("12.5") == 12.5
    with pytest.raises(UsageError):
        parse_timescale("inf")


def test_exported_l1_scheduled_builds_warning_free_and_matches_python(tmp_path):
    require("gcc", "make")  # .ci/run installs them: missing tools fail, never skip
    from hsv_casadi.core.model import STATE_NAMES
    assert main(["export-c", "--controller", "l1-scheduled", "--out", str(tmp_path)]) == 0
    res = subprocess.run(["make", "-C", str(tmp_path), "CC=gcc", "CFLAGS=-std=c99 -Wall -Wextra -Werror -O2"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    run = subprocess.run([str(tmp_path / "hsv_example")], capture_output=True, text=True, check=True)
    csv = np.genfromtxt(run.stdout.splitlines(), delimiter=",", names=True)
    py = simulate_scenario(SCENARIOS["paper-case2"], SimulationOptions(nominal=True, controller_kind="l1-scheduled"),
                           progress=False).runs[0].history
    paper = simulate_scenario(SCENARIOS["paper-case2"], SimulationOptions(nominal=True), progress=False).runs[0].history
    assert len(csv) == len(py["t"])
    worst = largest_relative_difference(csv, py, STATE_NAMES + ("beta_c", "delta_e", "phi"))
    assert worst <= 1e-12, f"largest relative difference C vs Python: {worst:.3g}"
    assert np.max(np.abs(csv["gamma"] - paper["gamma"])) > 1e-4  # it is not the paper's controller


def test_l1_scheduled_with_every_part_off_is_the_paper_controller():
    off = ScheduleSettings(gain_schedule=False, gamma_feedforward=False, flight_path_omega_c=1.2, gain_factor=1.0,
                           flight_path_pole_speed=1.0,
                           velocity_schedule=False, pitch_omega_c=6.0, pitch_gain_factor=1.0,
                           pitch_reference_speed=1.0)
    a = _short("l1-scheduled", seed=2, duration=120.0, kind_settings=off)
    b = _short("l1", seed=2, duration=120.0)
    for k in ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "rms_gamma_error_deg", "delta_e_max_deg"):
        assert a[k] == b[k]


def test_l1_check_scheduled_passes_on_the_cruise_and_where_the_velocity_gain_left_its_bounds(capsys):
    assert main(["l1-check", "--controller", "l1-scheduled", "--V-min", "4590", "--V-max", "4600",
                 "--h-min", "30000", "--h-max", "40000"]) == 0
    out = capsys.readouterr().out
    assert "6 trims" in out and "FAIL" not in out and "flight path (18)" in out
    # 5250 m/s / 50 km: the unscheduled velocity loop's input gain is 0.49, outside [5, 100]; scheduled it is
    # 27.7 (measured 27.74), the value at the paper's trim.
    assert main(["l1-check", "--controller", "l1-scheduled", "--V-min", "5250", "--V-max", "5250",
                 "--h-min", "50000", "--h-max", "50000", "--json"]) == 0
    import json
    summary = json.loads(capsys.readouterr().out)
    assert summary["passed"] and summary["checks"]["velocity omega in omega_hat bounds"]["value"] == \
        pytest.approx(27.73, rel=2e-3)
    assert summary["checks"]["flight path (18) at eps_CL = 1.255: ||G_gamma|| L_chi"]["margin"] > 0
    off = ScheduleSettings(velocity_schedule=False)
    from hsv_casadi.control.scheduled_check import scheduled_check, summarize
    old = summarize(scheduled_check(schedule=off, speeds=[5250.0], altitudes=[50000.0]))
    assert not old["passed"] and old["checks"]["velocity omega in omega_hat bounds"]["value"] == \
        pytest.approx(0.4898, rel=1e-3)


def test_campaign_spec_carries_start_and_timescale_into_runs_and_reproduce_commands():
    import shlex
    from hsv_casadi.cli import build_parser
    from sims import campaign as mc
    spec = mc.CampaignSpec(runs=2, controller_kind="l1-scheduled", start="uncertain-trim",
                           uncertainty_timescale=math.inf)
    opts = spec.options("seed", 5)
    assert opts.start == "uncertain-trim" and opts.uncertainty.correlation_time == math.inf
    assert opts.controller_kind == "l1-scheduled"
    args = build_parser().parse_args(shlex.split(spec.reproduce_command("seed-00005"))[1:])
    assert (args.start, parse_timescale(args.uncertainty_timescale), args.controller, args.seed) == \
        ("uncertain-trim", math.inf, "l1-scheduled", 5)
    assert mc.CampaignSpec.from_dict(spec.to_dict()) == spec
    default = mc.CampaignSpec(runs=1).options("seed", 1)
    assert default.start == "nominal-trim" and default.uncertainty.correlation_time == 10.0
    with pytest.raises(mc.CampaignError, match="correlation_time"):
        mc.CampaignSpec(runs=1, uncertainty_timescale=-1.0)


@pytest.mark.parametrize("schedule, pole_speed, pm_deg, tdm_s", [
    (ScheduleSettings(), 3.0, 38.9, 0.0700),  # shipped (x3): the loop's own crossover at 1.3 rad/s
    (ScheduleSettings(flight_path_pole_speed=1.0), 1.0, 6.0, 0.0063),  # the paper's pair: C_gamma's ~16 rad/s resonance
], ids=["shipped", "paper-pair"])
def test_the_flight_path_pole_pair_setting_reaches_the_loop_and_sets_its_margins(nominal_trim, schedule, pole_speed,
                                                                                pm_deg, tdm_s):
    """The pole pair of D_gamma in the built loop is at pole_speed (-10 +- 10j), and the flight-path loop broken at
    theta_c (paper's trim) has the measured margins of docs/FIDELITY.md ("The flight-path filter's pole pair")."""
    from hsv_casadi.control.controller import ControllerSettings
    from hsv_casadi.control.loop_analysis import sampled_loop
    from hsv_casadi.control.scheduled import scheduled_loop_settings
    roots = np.roots(scheduled_loop_settings(ControllerSettings(), schedule).flight_path.D_den)
    assert np.min(np.abs(roots - pole_speed * (-10 + 10j))) < 1e-9
    m = sampled_loop("l1-scheduled", nominal_trim, "flight_path", kind_settings=schedule).margins
    assert math.degrees(m.phase_margin) == pytest.approx(pm_deg, abs=0.1)
    assert m.delay_margin == pytest.approx(tdm_s, rel=0.02)

