"""Small contracts the drawn mutants found untested: the run files' envelope encoding, a manifest that is a link,
scenarios as values, a compiled flight of another layout, the report's SVG closing its figure, and the trim's
physical estimate of the nozzle angle."""
import dataclasses
import json

import numpy as np
import pytest

from hsv_casadi.core.output_folder import MANIFEST, MANIFEST_FORMAT, read_manifest
from sims import SCENARIOS
from sims import campaign as mc


def test_envelopes_are_stored_as_little_endian_float32_whatever_dtype_they_come_in(tmp_path):
    spec = mc.CampaignSpec(runs=1, seed=1, duration=3.0)
    (rid,) = spec.run_ids()
    env64 = np.array([0.1, 1.0 / 3.0, 2.5e-7])  # float64, as a caller may compute them
    m = {"max_abs_gamma_error_deg": 0.1, "max_abs_V_error_mps": 1.0, "gamma_error_pct_of_step": 9.0,
         "rms_gamma_error_deg": 0.03, "rms_V_error_mps": 0.3, "delta_e_min_deg": -1.0, "delta_e_max_deg": 1.0,
         "phi_min_deg": 0.0, "phi_max_deg": 0.0, "beta_c_max": 0.2, "saturated_throttle_samples": 0,
         "saturated_elevator_samples": 0, "saturated_nozzle_samples": 0}
    mc.save_run(tmp_path, spec, {"id": rid, "kind": "seed", "seed": 1, "corner": None, "status": "ok",
                                 "message": None, "metrics": [m], "diverged_at_s": None,
                                 "reproduce": spec.reproduce_command(rid), "timing": {},
                                 "envelopes": {"abs_V_error_mps": env64, "abs_gamma_error_deg": env64[::-1]}})
    doc = json.loads(mc.run_path(tmp_path, rid).read_text())
    assert doc["envelopes"]["abs_V_error_mps"]["dtype"] == "<f4"
    back = mc.load_run(tmp_path, spec, rid)["envelopes"]
    np.testing.assert_array_equal(back["abs_V_error_mps"], env64.astype(np.float32))
    np.testing.assert_array_equal(back["abs_gamma_error_deg"], env64[::-1].astype(np.float32))
    assert back["abs_V_error_mps"].dtype == np.float32


def test_a_manifest_that_is_a_link_is_not_read(tmp_path):
    """Never through a link: a link named like the manifest, even to a valid one, is no earlier output."""
    real = tmp_path / "elsewhere.json"
    real.write_text(json.dumps({"format": MANIFEST_FORMAT, "files": {}}))
    ours, linked = tmp_path / "ours", tmp_path / "linked"
    ours.mkdir()
    linked.mkdir()
    (ours / MANIFEST).write_bytes(real.read_bytes())
    (linked / MANIFEST).symlink_to(real)
    assert read_manifest(ours) == {"format": MANIFEST_FORMAT, "files": {}}
    assert read_manifest(linked) is None


def test_scenarios_are_values_hashable_and_never_changed_in_place():
    s = SCENARIOS["paper-case2"]
    assert {s: 1}[s] == 1 and hash(s) == hash(dataclasses.replace(s))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.duration = 1.0
    assert SCENARIOS["paper-case2"].duration == 800.0


def test_a_compiled_flight_of_another_layout_is_never_run(monkeypatch):
    from hsv_casadi.control.controller import build_controller
    from hsv_casadi.core.uncertain import PAPER_PARAMETERS
    from sims import driver

    class OtherLayout:
        @staticmethod
        def hsv_flight_sizes(sizes):
            sizes[0], sizes[1], sizes[2] = 1, 2, 3

    monkeypatch.setattr(driver, "library_by_key", lambda *args: OtherLayout())
    ctrl = build_controller()
    with pytest.raises(driver.DriverError, match=r"^compiled flight layout \(1, 2, 3\) != expected \("):
        driver._flight_library.__wrapped__(ctrl, 1, PAPER_PARAMETERS)


def test_the_reports_svg_of_a_figure_closes_it():
    from sims import report

    plt = report._plt()
    fig = plt.figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    before = plt.get_fignums()
    text = report.svg_markup(fig, "k")
    assert text.startswith("<svg") and fig.number in before and fig.number not in plt.get_fignums()


@pytest.mark.parametrize("kappa", [0.0, 0.3, 1.0])
def test_the_physical_estimate_splits_the_moment_as_kappa_asks(nominal_trim, kappa):
    """Its nozzle angle is asin(kappa dM / (T l)) (0 at kappa = 0), near the trim's own: measured 2.8e-5 rad off at
    kappa = 0.3, 2.7e-4 at 1 (the estimate ignores the nozzle's thrust component), alpha 1e-4 and 3.4e-4 rad off."""
    from hsv_casadi.core.model import vehicle_model
    from hsv_casadi.core.params import AeroCoefficients, VehicleParams
    from trim import trim
    from trim.diagnosis import physical_estimate

    model = vehicle_model(VehicleParams(), AeroCoefficients())
    V, h = nominal_trim.V, nominal_trim.h
    est = physical_estimate(model, V, h, 0.0, kappa, np.ones(model.n_parameters))
    point = trim(V, h, 0.0, kappa)
    if kappa == 0.0:
        assert est[3] == 0.0
    assert est[3] == pytest.approx(point.phi, abs=1e-3) and est[3] * point.phi >= 0.0
    assert est[0] == pytest.approx(point.alpha, abs=1e-3)


def test_the_compare_allocation_report_says_why_a_run_stopped(tmp_path, monkeypatch, capsys):
    """The text report of hsv compare-allocation prints a diverged run's message under its row."""
    import sims.compare_allocation as ca_mod
    from hsv_casadi.cli.main import main

    def row(allocator, status, diverged=None):
        return {"allocator": allocator, "status": status, "diverged": diverged, "max_abs_V_error_mps": 1.0,
                "rms_V_error_mps": 0.5, "max_abs_gamma_error_deg": 0.1, "rms_gamma_error_deg": 0.05,
                "max_abs_moment_error_Nm": 3.0, "rms_moment_error_Nm": 1.0, "saturated_elevator_time_s": 0.0,
                "saturated_nozzle_time_s": 0.0,
                "osqp_cross_check": {"problems": 10, "max_abs_delta_e_difference_rad": 0.0,
                                     "max_abs_phi_difference_rad": 0.0, "osqp_fallbacks": 0}}

    def fake(out, *args, **kwargs):
        for name in ("comparison.json", "open_loop.json", "open_loop.png", "closed_loop.png"):
            (out / name).write_text("{}")
        return {"paths": {}, "document": {
            "description": "paper-case2", "seed": 4, "open_loop_summary": [],
            "runs": [row("closed-form", "ok"),
                     row("qp", "diverged", "simulation stopped at t = 12.5000 s: state not finite")]}}

    monkeypatch.setattr(ca_mod, "run_comparison", fake)
    assert main(["compare-allocation", "--out", str(tmp_path / "cmp"), "--duration", "2", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    qp = next(i for i, ln in enumerate(lines) if ln.startswith("  qp "))
    assert lines[qp + 1] == "    simulation stopped at t = 12.5000 s: state not finite"
    assert not lines[qp - 1].startswith("    ")  # the ok run has no such line


def test_an_os_error_on_the_stage_is_reported_as_the_output_that_cannot_be_written(tmp_path):
    """An OSError about a file inside the staging folder (a full disk) leaves no stage and names --out."""
    import errno
    import os

    from hsv_casadi.core.errors import OutputLocationError
    from hsv_casadi.core.output_folder import open_output

    target = tmp_path / "out"
    with pytest.raises(OutputLocationError) as err:
        with open_output(target, ["a.txt"]) as stage:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(stage.path / "a.txt"))
    message = str(err.value)
    assert message.startswith(f"--out {target}: cannot be written: {os.strerror(errno.ENOSPC)} (")
    assert message.endswith("a.txt); nothing was written there")
    assert list(tmp_path.iterdir()) == []


def test_the_version_of_a_source_tree_never_installed_is_0_unknown(monkeypatch):
    import importlib.metadata

    import hsv_casadi

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(hsv_casadi, "__version__", None, raising=False)
    monkeypatch.delattr(hsv_casadi, "__version__")
    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert hsv_casadi.__getattr__("__version__") == "0+unknown" == hsv_casadi.__version__


def test_set_reaches_the_aero_coefficients_and_the_vehicle(tmp_path):
    """--set NAME=VALUE changes a VehicleParams or an AeroCoefficients field by its name."""
    import argparse

    from hsv_casadi.cli.study_args import apply_flags
    from sims.study import Study

    study = apply_flags(Study.default(), argparse.Namespace(set=["lift_alpha=0.5", "nozzle_arm=20"]))
    assert study.options.aero.lift_alpha == 0.5 and study.options.params.nozzle_arm == 20.0
    assert study.options.aero.drag_zero == Study.default().options.aero.drag_zero


def test_the_numpy_reference_loop_steps_on_numpy_scalars(monkeypatch):
    """time_python_loop(numpy=True) builds the NumPy-scalar step (the benchmark's 'NumPy scalars' figure)."""
    import hsv_casadi.bench.python_reference as pr

    asked = []
    real = pr.python_step
    monkeypatch.setattr(pr, "python_step", lambda fn, numpy=False: asked.append(numpy) or real(fn, numpy=numpy))
    pr.time_python_loop(0.002, numpy=True)
    pr.time_python_loop(0.002, numpy=False)
    assert asked == [True, False]
