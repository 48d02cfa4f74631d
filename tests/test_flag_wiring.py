"""Flags and settings that must reach the code they name (mutation survivors of issue 14).

Each CLI flag of ``hsv simulate`` / ``hsv export-fmu`` is checked where the library receives it (the
options the run is started with), and each controller setting is checked in one controller step
against the loop step it must call, so that a flag or setting silently ignored fails a test.
"""
import numpy as np
import pytest

import hsv_casadi.export.fmu
import sims.scenarios
from hsv_casadi.cli import main
from hsv_casadi.control.controller import AUX_NAMES, ControllerSettings, build_controller
from trim import trim

NOMINAL_V, NOMINAL_H = 4590.28, 33528.0


def _captured(monkeypatch, module, name):
    """Replace ``module.name`` by a stub that records its arguments and stops the command (exit 130)."""
    calls = []

    def stub(*args, **kwargs):
        calls.append((args, kwargs))
        raise KeyboardInterrupt  # the work would start here: the CLI reports "interrupted", exit 130

    monkeypatch.setattr(module, name, stub)
    return calls


@pytest.mark.parametrize("flags, expected", [
    ([], dict(seed=1, nominal=False, corner=None, allocator="closed-form", norm="truncated", dt=1e-3,
              velocity_reference="error", adaptation_input="applied", controller="l1", backend="compiled",
              substeps=1)),
    (["--seed", "7", "--allocator", "qp", "--norm", "instantaneous", "--dt", "2e-3", "--velocity-reference",
      "literal", "--adaptation-input", "commanded", "--controller", "baseline", "--backend", "vm",
      "--substeps", "3"],
     dict(seed=7, nominal=False, corner=None, allocator="qp", norm="instantaneous", dt=2e-3,
          velocity_reference="literal", adaptation_input="commanded", controller="baseline", backend="vm",
          substeps=3)),
    (["--nominal"], dict(nominal=True, corner=None)),
    (["--corner", "9"], dict(nominal=False, corner=9)),
])
def test_every_simulate_flag_reaches_the_run_options(flags, expected, monkeypatch, tmp_path, capsys):
    calls = _captured(monkeypatch, sims.scenarios, "simulate_scenario")
    code = main(["simulate", "--duration", "1", "--no-plots", "--quiet", "--out", str(tmp_path / "run"), *flags])
    assert code == 130, capsys.readouterr().err
    (scenario, options), _ = calls[0]
    c = options.controller
    got = dict(seed=options.seed, nominal=options.nominal, corner=options.uncertainty_corner, allocator=c.allocator,
               norm=c.norm, dt=c.dt, velocity_reference=c.velocity_reference, adaptation_input=c.adaptation_input,
               controller=options.controller_kind, backend=options.backend, substeps=options.substeps)
    assert {k: got[k] for k in expected} == expected
    assert scenario.duration == 1.0


@pytest.mark.parametrize("flags, expected", [
    ([], dict(seed=1, nominal=False, controller="l1", duration=800.0)),
    (["--seed", "4", "--controller", "baseline", "--duration", "3"],
     dict(seed=4, nominal=False, controller="baseline", duration=3.0)),
    (["--nominal"], dict(nominal=True)),
])
def test_every_export_fmu_flag_reaches_the_export(flags, expected, monkeypatch, tmp_path, capsys):
    calls = _captured(monkeypatch, hsv_casadi.export.fmu, "export_fmus")
    code = main(["export-fmu", "--out", str(tmp_path / "fmu"), *flags])
    assert code == 130, capsys.readouterr().err
    (_, scenario, options), _ = calls[0]
    got = dict(seed=options.seed, nominal=options.nominal, controller=options.controller_kind,
               duration=scenario.duration)
    assert {k: got[k] for k in expected} == expected


# ------------------------------------------------------------------ controller settings in one step

@pytest.fixture(scope="module")
def trim_point():
    return trim(NOMINAL_V, NOMINAL_H)


def _velocity_saturated_step(settings, point):
    """One controller step from rest on the trim with the velocity loop's D(s) state scaled so that its
    throttle command lies far above throttle_max; returns (ctrl, c0, c_next, aux)."""
    ctrl = build_controller(settings)
    c0 = ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)
    z = ctrl.layout["velocity.z"]
    c0[z] *= 40.0  # beta_c_raw = 40 x the trim throttle
    c_next, _, aux = ctrl.step(c0, point.x, point.V + 5.0, 0.0, 0.0)
    return ctrl, c0, np.asarray(c_next).ravel(), np.asarray(aux).ravel()


def _expected_velocity_state(ctrl, c0, point, aux, r, u_applied):
    vel = ctrl.layout["velocity"]
    V_r = aux[AUX_NAMES.index("V_r")]
    s_next, _ = ctrl.loops["velocity"].step(c0[vel], point.x[0] - V_r, r, u_applied)
    return np.asarray(s_next).ravel()


@pytest.mark.parametrize("adaptation_input", ["applied", "commanded"])
def test_adaptation_input_selects_what_the_velocity_laws_see(adaptation_input, trim_point):
    settings = ControllerSettings(adaptation_input=adaptation_input)
    ctrl, c0, c_next, aux = _velocity_saturated_step(settings, trim_point)
    raw = aux[AUX_NAMES.index("beta_c_unclipped")]
    assert raw > 2 * ctrl.params.throttle_max  # the clip is active
    u = ctrl.params.throttle_max if adaptation_input == "applied" else raw
    want = _expected_velocity_state(ctrl, c0, trim_point, aux, 0.0, u)
    np.testing.assert_allclose(c_next[ctrl.layout["velocity"]], want, rtol=1e-12, atol=1e-12)
    other = _expected_velocity_state(ctrl, c0, trim_point, aux, 0.0, raw if u != raw else ctrl.params.throttle_max)
    assert np.max(np.abs(other - want)) > 1e-6  # the two choices are distinguishable here


@pytest.mark.parametrize("velocity_reference", ["error", "literal"])
def test_velocity_reference_selects_the_reference_of_eq32(velocity_reference, trim_point):
    settings = ControllerSettings(velocity_reference=velocity_reference)
    ctrl, c0, c_next, aux = _velocity_saturated_step(settings, trim_point)
    V_r = aux[AUX_NAMES.index("V_r")]
    r = 0.0 if velocity_reference == "error" else V_r
    want = _expected_velocity_state(ctrl, c0, trim_point, aux, r, ctrl.params.throttle_max)
    np.testing.assert_allclose(c_next[ctrl.layout["velocity"]], want, rtol=1e-12, atol=1e-9)
    other = _expected_velocity_state(ctrl, c0, trim_point, aux, V_r - r, ctrl.params.throttle_max)
    assert np.max(np.abs(other - want)) > 1e-6


def test_qp_controller_rate_state_starts_and_is_logged_as_delta_e_phi(trim_point):
    """alloc_prev starts at the trim [delta_e, phi]; aux delta_e_prev / phi_prev are that state, in that order."""
    ctrl = build_controller(ControllerSettings(allocator="qp"))
    u0 = np.array([trim_point.u[0], 0.011, -0.007])  # distinct values: a swap or an off-by-one shows
    c0 = ctrl.initial_state(trim_point.x, u0, 0.0, trim_point.V, 0.0)
    np.testing.assert_array_equal(c0[ctrl.layout["alloc_prev"]], u0[1:3])
    c_next, u, aux = (np.asarray(v).ravel() for v in ctrl.step(c0, trim_point.x, trim_point.V, 0.0, 0.0))
    assert aux[AUX_NAMES.index("delta_e_prev")] == u0[1]
    assert aux[AUX_NAMES.index("phi_prev")] == u0[2]
    np.testing.assert_array_equal(c_next[ctrl.layout["alloc_prev"]], u[1:3])  # the next rate state is the command


@pytest.mark.parametrize("flags, expected", [
    ([], dict(runs=100, seed=1, corners=False, allocator="closed-form", controller_kind="l1", duration=None,
              backend="compiled", vehicle=())),
    (["--runs", "3", "--seed", "9", "--corners", "--allocator", "qp", "--controller", "baseline", "--duration", "2",
      "--backend", "vm", "--set", "nozzle_arm=20", "--set", "mass=130000"],
     dict(runs=3, seed=9, corners=True, allocator="qp", controller_kind="baseline", duration=2.0, backend="vm",
          vehicle=(("mass", 130000.0), ("nozzle_arm", 20.0)))),
])
def test_every_montecarlo_flag_reaches_the_campaign_spec(flags, expected, monkeypatch, tmp_path, capsys):
    import sims.campaign
    calls = _captured(monkeypatch, sims.campaign, "run_campaign")
    code = main(["montecarlo", "--quiet", "--no-plots", "--workers", "1", "--out", str(tmp_path / "mc"), *flags])
    assert code == 130, capsys.readouterr().err
    (spec, _), _ = calls[0]
    assert {k: getattr(spec, k) for k in expected} == expected


@pytest.mark.parametrize("value", ["0", "-1", "20.5", "nan", "inf"])
def test_compare_allocation_refuses_an_elevator_limit_outside_its_range(value, monkeypatch, tmp_path, capsys):
    """--elevator-limit-deg in (0, 20] deg, checked before any work (the comparison would start at exit 130)."""
    import sims.compare_allocation
    calls = _captured(monkeypatch, sims.compare_allocation, "run_comparison")
    code = main(["compare-allocation", "--elevator-limit-deg", value, "--quiet", "--out", str(tmp_path / "cmp")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not calls
    assert err == [f"hsv compare-allocation: error: --elevator-limit-deg must be in (0, 20] deg, got {float(value):g}"]
    assert not (tmp_path / "cmp").exists()


@pytest.mark.parametrize("flag", ["--max-gamma-error-deg", "--max-V-error-mps"])
@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_montecarlo_refuses_a_bad_threshold_before_any_run(flag, value, monkeypatch, tmp_path, capsys):
    import sims.campaign
    calls = _captured(monkeypatch, sims.campaign, "run_campaign")
    code = main(["montecarlo", "--quiet", "--no-plots", "--runs", "2", "--out", str(tmp_path / "mc"), flag, value])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not calls
    assert len(err) == 1 and flag in err[0] and "valid range: a finite number >= 0" in err[0], err
