"""QP allocator in the closed loop, and hsv compare-allocation."""
import dataclasses
import json

import numpy as np
import pytest

from sims.compare_allocation import open_loop_sweep
from allocation.qp import QPAllocatorSettings
from hsv_casadi.cli import main
from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.core.params import VehicleParams
from sims import SCENARIOS, SimulationOptions, simulate_scenario


@pytest.mark.parametrize("wide", [False, True])
def test_unbinding_qp_gives_the_closed_form_closed_loop(wide):
    sc = dataclasses.replace(SCENARIOS["paper-case2"], duration=300.0)
    kw, qp_settings = {}, {}
    if wide:  # limits so wide that nothing can bind
        kw = dict(params=VehicleParams(elevator_limit=1.5, nozzle_limit=1.5))
        qp_settings = dict(qp=QPAllocatorSettings(elevator_rate_limit=float("inf"), nozzle_rate_limit=float("inf")))
    cf = simulate_scenario(sc, SimulationOptions(seed=4, controller=ControllerSettings(allocator="closed-form", **qp_settings),
                                                 **kw), progress=False).runs[0].history
    qp = simulate_scenario(sc, SimulationOptions(seed=4, controller=ControllerSettings(allocator="qp", **qp_settings),
                                                 **kw), progress=False).runs[0].history
    for k in ("V_error", "gamma_error"):
        assert np.max(np.abs(cf[k] - qp[k])) <= 1e-6 * np.max(np.abs(cf[k]))
    assert qp["sat_elevator"].sum() == qp["sat_nozzle"].sum() == 0


def test_open_loop_sweep_qp_meets_every_reachable_demand():
    res = open_loop_sweep(0.5 * np.pi / 180, n=61)
    qbar = [c["dynamic_pressure_Pa"] for c in res["conditions"]]
    assert qbar == sorted(qbar, reverse=True)  # from high to low dynamic pressure
    for c in res["conditions"]:
        assert c["reachable_fraction_qp"] == 1.0
        assert c["reachable_fraction_closed_form"] < 0.5 and c["closed_form_falls_short_where_qp_meets"] > 0
        m = np.array(c["qp_moment_Nm"])
        assert np.all(np.diff(m) >= -1e-9 * c["authority_Nm"])  # monotonic in the demand
        assert np.all(np.abs(c["qp_delta_e"]) <= 0.5 * np.pi / 180 + 1e-15)


def test_compare_allocation_cli(capsys, tmp_path):
    code = main(["compare-allocation", "--out", str(tmp_path), "--duration", "200", "--quiet", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    runs = {r["allocator"]: r for r in doc["runs"]}
    assert runs["closed-form"]["status"] == "diverged"  # the clipped split loses the pitch axis
    assert runs["qp"]["status"] == "ok" and runs["qp"]["max_abs_gamma_error_deg"] < 0.2
    assert runs["qp"]["saturated_elevator_time_s"] > 20  # 41 s of 200 s on the reduced limit; the nozzle takes over
    assert runs["qp"]["max_abs_moment_error_Nm"] < 1e-5 * runs["qp"]["max_abs_moment_demand_Nm"]
    chk = runs["qp"]["osqp_cross_check"]
    assert chk["max_abs_delta_e_difference_rad"] <= 1e-6 and chk["max_abs_phi_difference_rad"] <= 1e-6
    metrics_keys = set(simulate_scenario(dataclasses.replace(SCENARIOS["paper-case2"], duration=1.0),
                                         SimulationOptions(nominal=True), progress=False).metrics[0])
    assert metrics_keys <= set(runs["qp"]) and metrics_keys <= set(runs["closed-form"])
    for f in ("comparison.json", "open_loop.json", "open_loop.png", "closed_loop.png"):
        assert (tmp_path / f).stat().st_size > 0


def test_compare_allocation_text_report_shows_the_documents_numbers(capsys, tmp_path):
    """The printed tables are the written document's numbers: each run's row (in the document's order), the
    OSQP cross-check of the QP run, and each open-loop condition, read back from comparison.json."""
    import re

    out = tmp_path / "cmp"
    assert main(["compare-allocation", "--out", str(out), "--duration", "20", "--quiet"]) == 0
    text = capsys.readouterr().out.splitlines()
    doc = json.loads((out / "comparison.json").read_text())
    number = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|nan|inf"
    rows = [line.split() for line in text if line.startswith("  ") and line.split()[0] in ("closed-form", "qp")]
    assert [r[0] for r in rows] == [m["allocator"] for m in doc["runs"]]
    keys = ("max_abs_V_error_mps", "rms_V_error_mps", "max_abs_gamma_error_deg", "rms_gamma_error_deg",
            "max_abs_moment_error_Nm", "rms_moment_error_Nm", "saturated_elevator_time_s", "saturated_nozzle_time_s")
    for row, m in zip(rows, doc["runs"]):
        assert row[1] == m["status"]
        shown = [float(v) for v in row[2:]]
        assert len(shown) == len(keys)
        for value, key in zip(shown, keys):
            tolerance = dict(abs=0.051) if key.endswith("_time_s") else dict(rel=6e-3, abs=1e-300)  # 0.1 s; 3-4 digits
            assert value == pytest.approx(m[key], **tolerance), key
    qp = next(m for m in doc["runs"] if m["allocator"] == "qp")["osqp_cross_check"]
    line = next(t for t in text if "OSQP on the QP run's" in t)
    problems, d_delta_e, d_phi, fallbacks = re.findall(number, line.split("run's", 1)[1])
    assert int(problems) == qp["problems"] > 0 and int(fallbacks) == qp["osqp_fallbacks"]
    # fallbacks are OSQP's, counted on the QP run's problems; the closed form has none
    assert {m["allocator"]: m["allocator_fallbacks"] for m in doc["runs"]} == {"closed-form": 0,
                                                                               "qp": qp["osqp_fallbacks"]}
    assert float(d_delta_e) == pytest.approx(qp["max_abs_delta_e_difference_rad"], rel=6e-3, abs=1e-300)
    assert float(d_phi) == pytest.approx(qp["max_abs_phi_difference_rad"], rel=6e-3, abs=1e-300)
    conditions = [t for t in text if t.startswith("  h = ")]
    assert len(conditions) == len(doc["open_loop_summary"]) > 0
    for t, c in zip(conditions, doc["open_loop_summary"]):
        h_km, qbar_kPa, cf_pct, qp_pct = (float(v) for v in re.findall(number, t))
        assert h_km == round(c["altitude_m"] / 1e3) and qbar_kPa == pytest.approx(c["dynamic_pressure_Pa"] / 1e3, abs=0.051)
        assert cf_pct == pytest.approx(100 * c["reachable_fraction_closed_form"], abs=0.051)
        assert qp_pct == pytest.approx(100 * c["reachable_fraction_qp"], abs=0.051)
