"""Step-response metrics of the reference steps: python-control's ``step_info`` as the oracle, and a real run."""
import dataclasses
import json
import math

import numpy as np
import pytest

control = pytest.importorskip("control")

from hsv_casadi.control.references import ReferenceScenario  # noqa: E402
from sims import SCENARIOS, SimulationOptions, simulate_scenario  # noqa: E402
from sims.step_metrics import reference_step_metrics, step_info_of, summary_lines  # noqa: E402

T = np.linspace(0.0, 30.0, 3001)  # s, 10 ms samples


def _first_order(t, tau=2.0):
    return 1.0 - np.exp(-t / tau)


def _second_order(t, zeta=0.3, wn=1.5):
    wd = wn * math.sqrt(1 - zeta**2)
    return 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


@pytest.mark.parametrize("response", [_first_order, _second_order, lambda t: -0.7 * _second_order(t, 0.5, 0.8)])
def test_equals_python_controls_step_info_on_sampled_data(response):
    y = response(T)
    ours, theirs = step_info_of(T, y), control.step_info(y, T)
    # the same conventions on the same samples: equal to round-off (measured: bit-equal)
    assert ours["rise_time_s"] == pytest.approx(theirs["RiseTime"], abs=1e-12)
    assert ours["settling_time_s"] == pytest.approx(theirs["SettlingTime"], abs=1e-12)
    assert ours["overshoot_pct"] == pytest.approx(theirs["Overshoot"], abs=1e-9)
    assert ours["final_value"] == theirs["SteadyStateValue"]


def test_near_the_analytic_systems_step_info():
    """Against step_info of the systems themselves (their own time grid, the DC gain as final value)."""
    first = step_info_of(T, _first_order(T))
    second = step_info_of(T, _second_order(T))
    sys1 = control.tf([1.0], [2.0, 1.0])
    sys2 = control.tf([1.5**2], [1.0, 2 * 0.3 * 1.5, 1.5**2])
    a1, a2 = control.step_info(sys1), control.step_info(sys2)
    # tau ln 9 = 4.394 s; the samples' 10 ms resolution bounds the difference
    assert first["rise_time_s"] == pytest.approx(2.0 * math.log(9), abs=0.011)
    # python-control's own grid for the system is coarser (measured: 4.326 s against our 4.390 s)
    assert first["rise_time_s"] == pytest.approx(a1["RiseTime"], abs=0.15)
    # exp(-pi zeta / sqrt(1 - zeta^2)) = 37.2 %
    assert second["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * 0.3 / math.sqrt(1 - 0.09)), rel=1e-3)
    assert second["overshoot_pct"] == pytest.approx(a2["Overshoot"], rel=1e-2)
    assert second["settling_time_s"] == pytest.approx(a2["SettlingTime"], abs=0.2)  # measured 7.49 s vs 7.60 s


def test_steps_are_normalized_windowed_and_their_error_is_si():
    """A synthetic history: each step's metrics are those of its normalized window; error in SI units."""
    ref = ReferenceScenario(V0=4600.0, gamma0=0.0, V_step_times=(10.0,), V_step_sizes=(200.0,),
                            gamma_step_times=(10.0, 40.0), gamma_step_sizes=(0.02, -0.03))
    t = np.arange(0.0, 70.0 + 1e-9, 0.01)
    y1 = np.where(t >= 10, _second_order(np.maximum(t - 10, 0)), 0.0)
    V = 4600.0 + 200.0 * 0.99 * y1  # settles 1 % short of the command
    gamma = 0.02 * np.where(t >= 10, _first_order(np.maximum(t - 10, 0)), 0.0)
    gamma = np.where(t >= 40, gamma[np.searchsorted(t, 40.0) - 1] - 0.03 * _first_order(np.maximum(t - 40, 0), 4.0),
                     gamma)
    rows = reference_step_metrics({"t": t, "V": V, "gamma": gamma}, ref, 70.0)
    assert [(r["channel"], r["t_step_s"], r["window_end_s"]) for r in rows] == [
        ("V", 10.0, 70.0), ("gamma", 10.0, 40.0), ("gamma", 40.0, 70.0)]
    w = t >= 10
    expect = step_info_of(t[w] - 10, 0.99 * y1[w])
    assert {k: rows[0][k] for k in expect} == pytest.approx(expect, rel=1e-12)
    assert rows[0]["steady_state_error"] == pytest.approx(V[-1] - 4800.0, abs=1e-9)
    assert rows[0]["steady_state_error"] == pytest.approx(-2.0, abs=0.05)  # the 1 % short, m/s
    g1 = (t >= 10) & (t < 40)
    assert rows[1]["rise_time_s"] == pytest.approx(step_info_of(t[g1] - 10, gamma[g1] / 0.02)["rise_time_s"])
    assert rows[1]["commanded"] == pytest.approx(0.02) and rows[2]["commanded"] == pytest.approx(-0.01)
    # the second gamma step relative to its pre-step value: a first-order lag of tau = 4 s, tau ln 9
    # (the window's last value 1 - exp(-7.5) and the 10 ms samples: measured 8.770 s for 8.789 s)
    assert rows[2]["rise_time_s"] == pytest.approx(4.0 * math.log(9), abs=0.03)
    assert rows[2]["overshoot_pct"] == 0.0
    assert rows[2]["steady_state_error"] == pytest.approx(gamma[-1] - (-0.01), abs=1e-15)


def test_a_step_at_the_last_instant_or_outside_the_run_has_no_row():
    """A step commanded at t = duration (or after the end) has no response inside the run: no row, and it does
    not cut the window of the step before it; a step at t = 0 has its row (NaN: no sample before it)."""
    ref = ReferenceScenario(V_step_times=(0.0, 10.0, 70.0, 80.0), V_step_sizes=(50.0, 100.0, 100.0, 100.0),
                            gamma_step_times=(), gamma_step_sizes=())
    t = np.arange(0.0, 70.0 + 1e-9, 0.05)
    V = ref.V0 + 100.0 * np.where(t >= 10, _first_order(np.maximum(t - 10, 0)), 0.0)
    rows = reference_step_metrics({"t": t, "V": V, "gamma": np.zeros_like(t)}, ref, 70.0)
    assert [(r["channel"], r["t_step_s"], r["window_end_s"]) for r in rows] == [("V", 0.0, 10.0), ("V", 10.0, 70.0)]
    assert math.isnan(rows[0]["rise_time_s"]) and rows[1]["rise_time_s"] == pytest.approx(2.0 * math.log(9), abs=0.06)


def test_a_window_without_finite_samples_is_nan():
    ref = ReferenceScenario(V_step_times=(5.0,), V_step_sizes=(100.0,), gamma_step_times=(), gamma_step_sizes=())
    t = np.arange(0.0, 10.0, 0.05)
    V = np.where(t < 5, ref.V0, np.nan)  # diverged at the step
    (row,) = reference_step_metrics({"t": t, "V": V, "gamma": np.zeros_like(t)}, ref, 10.0)
    assert math.isnan(row["rise_time_s"]) and math.isnan(row["steady_state_error"])


def test_a_run_that_diverges_inside_a_window_gives_nan_not_the_response_up_to_the_nan():
    ref = ReferenceScenario(V_step_times=(10.0,), V_step_sizes=(100.0,), gamma_step_times=(), gamma_step_sizes=())
    t = np.arange(0.0, 100.0, 0.05)
    V = ref.V0 + 100.0 * np.where(t >= 10, _first_order(np.maximum(t - 10, 0)), 0.0)
    (settled,) = reference_step_metrics({"t": t, "V": V, "gamma": np.zeros_like(t)}, ref, 100.0)
    assert settled["rise_time_s"] == pytest.approx(2.0 * math.log(9), abs=0.06)  # tau ln 9 at 50 ms samples
    V[t >= 20] = np.nan  # diverged 10 s after the step
    (row,) = reference_step_metrics({"t": t, "V": V, "gamma": np.zeros_like(t)}, ref, 100.0)
    assert all(math.isnan(row[k]) for k in ("rise_time_s", "settling_time_s", "overshoot_pct", "steady_state_error"))


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    scenario = dataclasses.replace(SCENARIOS["paper-case2"], duration=400.0)
    result = simulate_scenario(scenario, SimulationOptions(nominal=True), progress=False)
    return scenario, result


def test_a_real_run_has_the_metrics_of_each_step(short_run):
    scenario, result = short_run
    steps = result.metrics[0]["reference_steps"]
    ref = scenario.reference
    # paper-case2 over 400 s: the V step at 100 s and the gamma steps at 100 and 350 s (600 s is past the end)
    assert [(s["channel"], s["t_step_s"]) for s in steps] == [("V", 100.0), ("gamma", 100.0), ("gamma", 350.0)]
    for s in steps:
        length = s["window_end_s"] - s["t_step_s"]
        assert 0 < s["rise_time_s"] < length and 0 < s["settling_time_s"] < length
        assert 0 <= s["overshoot_pct"] < 5
    V, g1, g2 = steps
    assert V["step_size"] == ref.V_step_sizes[0] and V["commanded"] == ref.V0 + ref.V_step_sizes[0]
    # measured: V within 6.6 m/s of its command at 400 s, the first gamma step within 0.03 deg at 350 s
    assert abs(V["steady_state_error"]) < 10.0 and abs(g1["steady_state_error"]) < math.radians(0.05)
    # the reference filter F_gamma is the slow part: the response rises over tens of seconds
    assert 20 < g1["rise_time_s"] < 150
    lines = summary_lines(result.metrics)
    assert "gamma step +0.8 deg at 100 s" in lines[2] and "deg at 350 s" in lines[2]


def test_metrics_json_keeps_its_keys_and_adds_the_steps(short_run, tmp_path):
    from sims.scenarios import save_results  # noqa: PLC0415

    _, result = short_run
    paths = save_results(result, tmp_path)
    run = json.loads(paths["metrics"].read_text())["runs"][0]
    keys = list(run)
    assert keys[-1] == "reference_steps" and "max_abs_gamma_error_deg" in keys and "wall_time_s" in keys
    assert run["reference_steps"][0]["unit"] == "m/s" and run["reference_steps"][1]["unit"] == "rad"
