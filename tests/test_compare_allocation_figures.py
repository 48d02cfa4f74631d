"""``hsv compare-allocation``'s figures: which data is on which panel, in which unit, under which labels.

Synthetic sweep and flights (two allocators, two conditions): the drawing is under test, not the solvers.
"""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import sims.compare_allocation as ca_mod
from hsv_casadi.core.params import VehicleParams

DEMAND = np.linspace(-2e6, 2e6, 9)


def _condition(scale):
    return {"altitude_m": 30e3 * scale, "dynamic_pressure_Pa": 40e3 * scale, "demand_Nm": DEMAND,
            "qp_moment_Nm": 0.9 * DEMAND * scale, "closed_form_moment_Nm": 0.8 * DEMAND * scale,
            "qp_delta_e": 1e-7 * DEMAND * scale, "closed_form_delta_e": 2e-7 * DEMAND * scale,
            "qp_phi": -1e-7 * DEMAND * scale, "closed_form_phi": -3e-7 * DEMAND * scale}


def _flight(offset, seed=4):
    t = np.linspace(0.0, 10.0, 11)
    h = {"t": t, "gamma_error": 1e-3 * (t + offset), "V_error": 0.1 * (t - offset),
         "delta_e": 0.01 * np.sin(t + offset), "phi": 0.02 * np.cos(t + offset)}
    return SimpleNamespace(runs=[SimpleNamespace(history=h)], metrics=[{"status": "ok"}],
                           options=SimpleNamespace(seed=seed))


@pytest.fixture(scope="module")
def figures():
    open_loop = {"conditions": [_condition(1.0), _condition(1.5)], "kappa": 0.5, "elevator_limit_deg": 10.0,
                 "nozzle_limit_deg": 15.0}
    params = VehicleParams().replace(elevator_limit=math.radians(10.0))
    closed = {"results": {"closed-form": _flight(0.0), "qp": _flight(1.0)}, "params": params,
              "scenario": SimpleNamespace(description="paper-case2, 10 s")}
    captured = {}
    with pytest.MonkeyPatch.context() as m:
        m.setattr(ca_mod, "save_figure", lambda fig, path: captured.setdefault(path.name, fig) and path)
        m.setattr(ca_mod, "make_folder", lambda path: None)
        ca_mod.plot_comparison(open_loop, closed, "unused")
    return open_loop, closed, captured


def test_the_open_loop_panels_are_moment_elevator_nozzle_against_the_demand_in_mn_m_and_degrees(figures):
    open_loop, _, figs = figures
    a, b, c = figs["open_loop.png"].axes
    assert [(ax.get_title(), ax.get_xlabel(), ax.get_ylabel()) for ax in (a, b, c)] == [
        ("(a) achieved moment", "demanded ΔM [MN m]", "achieved ΔM [MN m]"),
        ("(b) elevator", "demanded ΔM [MN m]", "δ_e [deg]"),
        ("(c) nozzle", "demanded ΔM [MN m]", "φ [deg]")]
    for k, cond in enumerate(open_loop["conditions"]):
        qp_a, cf_a = a.get_lines()[2 * k:2 * k + 2]
        np.testing.assert_allclose(qp_a.get_xdata(), DEMAND / 1e6)
        np.testing.assert_allclose(qp_a.get_ydata(), cond["qp_moment_Nm"] / 1e6)
        np.testing.assert_allclose(cf_a.get_ydata(), cond["closed_form_moment_Nm"] / 1e6)
        for ax, key in ((b, "delta_e"), (c, "phi")):
            qp, cf = ax.get_lines()[2 * k:2 * k + 2]
            np.testing.assert_allclose(qp.get_xdata(), DEMAND / 1e6)
            np.testing.assert_allclose(qp.get_ydata(), np.degrees(cond[f"qp_{key}"]))
            np.testing.assert_allclose(cf.get_ydata(), np.degrees(cond[f"closed_form_{key}"]))
            assert qp.get_linestyle() == "-" and cf.get_linestyle() == "--"  # solid: QP, dashed: closed form
    assert len(b.get_lines()) == len(c.get_lines()) == 4 and a.get_lines()[-1].get_label() == "achieved = demanded"
    diagonal = a.get_lines()[-1]  # a thin black dotted guide, under the curves it guides
    assert (diagonal.get_color(), diagonal.get_linestyle(), diagonal.get_linewidth()) == ("k", ":", 0.8)
    assert all(ln.get_linewidth() in (1.2, 1.8) for ln in [*a.get_lines()[:-1], *b.get_lines(), *c.get_lines()])


def test_the_closed_loop_panels_are_the_errors_and_deflections_of_each_allocator_in_degrees(figures):
    _, closed, figs = figures
    axes = figs["closed_loop.png"].axes
    assert [(ax.get_title(), ax.get_ylabel()) for ax in axes] == [
        ("(a) flight-path error", "γ − γ_r [deg]"), ("(b) velocity error", "V − V_r [m/s]"),
        ("(c) elevator (dotted: reduced limit)", "δ_e [deg]"), ("(d) nozzle", "φ [deg]")]
    assert [ax.get_xlabel() for ax in axes] == ["", "", "time [s]", "time [s]"]
    for n, (name, res) in enumerate(closed["results"].items()):
        h = res.runs[0].history
        for ax, key, scale in ((axes[0], "gamma_error", 180 / math.pi), (axes[1], "V_error", 1.0),
                               (axes[2], "delta_e", 180 / math.pi), (axes[3], "phi", 180 / math.pi)):
            line = ax.get_lines()[n]
            assert line.get_label() == name
            np.testing.assert_allclose(line.get_ydata(), h[key] * scale, rtol=1e-12)
    limits = sorted(ln.get_ydata()[0] for ln in axes[2].get_lines()[2:])
    assert limits == pytest.approx([-10.0, 10.0])
