"""The shipped study envelope-sweep (sims/studies/envelope-sweep.toml): 4590 -> 5250 m/s, 33.5 -> 50 km."""
import dataclasses
import math

import numpy as np
import pytest

from hsv_casadi.control.references import reference_trajectory
from hsv_casadi.core.units import DEG
from sims.scenarios import SCENARIOS, simulate_scenario
from sims.study import Study
from trim import trim


@pytest.fixture(scope="module")
def study():
    return Study.from_scenario("envelope-sweep")


def _reference_altitude(scenario):
    """h_r(t) = h0 + integral of V_r sin(gamma_r) dt (trapezoidal, 20 Hz): the altitude the references fly."""
    r = reference_trajectory(0.05, scenario.duration, scenario.reference)
    climb = 0.5 * (r.V_r[1:] * np.sin(r.gamma_r[1:]) + r.V_r[:-1] * np.sin(r.gamma_r[:-1])) * 0.05
    return r, scenario.altitude + np.concatenate([[0.0], np.cumsum(climb)])


def test_envelope_sweep_is_shipped_flies_l1_scheduled_with_paper_case2_step_sizes(study):
    sc = study.scenario
    assert study.options.controller_kind == "l1-scheduled" and sc.name in SCENARIOS
    case2 = SCENARIOS["paper-case2"]
    assert sorted(sc.reference.gamma_step_sizes) == pytest.approx(sorted(case2.reference.gamma_step_sizes), abs=1e-15)
    assert sc.reference.V0 == case2.reference.V0 and sc.altitude == case2.altitude
    assert sc.reference.V0 + sum(sc.reference.V_step_sizes) == pytest.approx(5250.0, abs=1e-9)


def test_envelope_sweep_reference_reaches_5250_mps_and_50_km_within_the_throttle_limit(study):
    r, h = _reference_altitude(study.scenario)
    assert r.V_r[-1] == pytest.approx(5250.0, abs=0.5)  # measured 5250.0003
    assert h[-1] == pytest.approx(50000.0, abs=100.0)  # measured 49988 m
    assert h.max() < 50100.0  # measured 50000.3 m: the level ceiling at 5250 m/s is ~50.5 km (beta = 2)
    assert abs(r.gamma_r[-1]) < 1e-3 * DEG
    # the vehicle trims level at the start and at the end of the reference
    assert trim(r.V_r[0], h[0], 0.0, 0.2).beta < 1.0
    assert trim(r.V_r[-1], h[-1], 0.0, 0.5).beta < 2.0


def test_envelope_sweep_flies_nominal_without_touching_the_throttle_limit(study):
    res = simulate_scenario(study.scenario, dataclasses.replace(study.options, nominal=True))
    m, hist = res.metrics[0], res.runs[0].history
    assert m["status"] == "ok" and m["saturated_throttle_samples"] == 0
    assert m["beta_c_max"] < 1.5  # measured 1.249 (the level trim at 5250 m/s / 50 km: 1.23)
    assert hist["V"][-1] == pytest.approx(5250.0, abs=2.0)  # measured 5250.0003
    assert hist["h"][-1] == pytest.approx(50000.0, abs=300.0)  # measured 50000.3
    assert m["gamma_error_pct_of_step"] < 1.0  # measured 0.501 %
    assert not math.isnan(m["max_abs_V_error_mps"]) and m["max_abs_V_error_mps"] < 1.0  # measured 0.496


def test_a_campaign_of_the_shipped_sweep_with_another_controller_drops_the_studys_kind_settings():
    from sims.campaign import CampaignSpec
    from hsv_casadi.control.scheduled import ScheduleSettings
    other = CampaignSpec(scenario="envelope-sweep", runs=1, controller_kind="l1").options("seed", 3)
    assert other.controller_kind == "l1" and other.kind_settings is None and other.seed == 3
    own = CampaignSpec(scenario="envelope-sweep", runs=1).options("seed", 3)
    assert own.controller_kind == "l1-scheduled" and own.kind_settings == ScheduleSettings()


def test_exported_c_of_the_sweep_builds_warning_free_matches_python_and_carries_both_new_schedules(study, tmp_path):
    """The final design's export-c flies the sweep (5250 m/s, 50 km, far from the design trim) like Python,
    and each of the velocity and flight-path input schedules alone changes that flight by far more than
    the comparison's tolerance (an export that dropped either would fail)."""
    import subprocess

    from hsv_casadi.cli import main
    from hsv_casadi.control.scheduled import ablation
    from hsv_casadi.core.model import STATE_NAMES
    from tests.ctools import largest_relative_difference, require

    require("gcc", "make")
    assert main(["export-c", "--scenario", "envelope-sweep", "--out", str(tmp_path)]) == 0
    res = subprocess.run(["make", "-C", str(tmp_path), "CC=gcc", "CFLAGS=-std=c99 -Wall -Wextra -Werror -O2"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "warning" not in (res.stdout + res.stderr).lower(), res.stdout + res.stderr
    run = subprocess.run([str(tmp_path / "hsv_example")], capture_output=True, text=True, check=True)
    csv = np.genfromtxt(run.stdout.splitlines(), delimiter=",", names=True)

    def fly(**kw):
        return simulate_scenario(study.scenario, dataclasses.replace(study.options, nominal=True, **kw),
                                 progress=False).runs[0].history

    py = fly()
    assert len(csv) == len(py["t"]) == 19000
    assert largest_relative_difference(csv, py, STATE_NAMES + ("beta_c", "delta_e", "phi")) <= 1e-12  # measured 0
    assert csv["V"][-1] == pytest.approx(5250.0, abs=2.0) and csv["h"][-1] == pytest.approx(50000.0, abs=300.0)
    no_velocity = fly(kind_settings=ablation(True, True, velocity_schedule=False))
    no_flight_path = fly(kind_settings=ablation(True, True, flight_path_input_schedule=False))
    # measured: without the velocity schedule max |dV| 0.205 m/s (without the flight-path input one 1.6e-5);
    # without the flight-path input schedule max |d gamma| 2.13e-7 rad (without the velocity one 8.1e-8)
    assert np.max(np.abs(csv["V"] - no_velocity["V"])) > 0.05
    assert np.max(np.abs(csv["gamma"] - no_flight_path["gamma"])) > 1e-7
