"""``hsv compare-allocation``: closed-form kappa split (35) against the constrained QP.

Open loop: at trim points along V = 4590.28 m/s from 30 to 48 km (dynamic pressure from high to
low, all inside the trim map), sweep the demanded control moment and compare what each
allocator achieves with a thermally reduced elevator limit.  Closed loop: the paper-case2
references flown elevator-first (kappa = 0) with the same reduced limit, both allocators on the
same seed.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Optional

import numpy as np

from allocation.closed_form import allocate
from allocation.osqp_allocator import QPAllocator
from allocation.qp import QPAllocatorSettings, exact_allocation
from hsv_casadi.core.effectiveness import elevator_effectiveness, nozzle_authority
from hsv_casadi.core.params import NOMINAL_SPEED, VehicleParams
from hsv_casadi.core.figures import pyplot, save_figure
from hsv_casadi.core.output_folder import make_folder, write_file
from hsv_casadi.core.units import DEG, to_deg
from trim import trim

from .scenarios import SCENARIOS, KappaSchedule, Scenario, SimulationOptions, simulate_scenario

OPEN_LOOP_ALTITUDES = (28000.0, 33528.0, 38000.0, 42000.0)  # m: q_bar from ~280 to ~40 kPa at V = 4590 m/s, all trimmable


def open_loop_sweep(elevator_limit: float, kappa: float = 0.3, V: float = NOMINAL_SPEED,
                    altitudes=OPEN_LOOP_ALTITUDES, n: int = 241, params: VehicleParams = VehicleParams()) -> dict:
    """Achieved moment of both allocators over a sweep of demanded moment at several trims.

    Parameters
    ----------
    elevator_limit : float
        Reduced elevator limit, rad (the nozzle keeps ``params.nozzle_limit``).
    kappa : float
        Preferred nozzle share.
    V : float
        Speed of the trim points, m/s.
    altitudes : sequence of float
        Trim altitudes, m.
    n : int
        Demand samples per condition.
    params : VehicleParams
        Vehicle (its elevator limit is replaced by ``elevator_limit``).
    """
    P = dataclasses.replace(params, elevator_limit=elevator_limit)
    settings = QPAllocatorSettings()
    out = []
    for h in altitudes:
        pt = trim(V, h, 0.0, kappa, params=params)
        E = elevator_effectiveness(pt.dynamic_pressure, P)
        B = nozzle_authority(pt.thrust, P)
        authority = E * P.elevator_limit + B * math.sin(P.nozzle_limit)
        demand = np.linspace(-1.25, 1.25, n) * authority
        cf = allocate(demand, kappa, pt.dynamic_pressure, pt.thrust, P)
        ex = exact_allocation(demand, kappa, pt.dynamic_pressure, pt.thrust, 0.0, 0.0, 1e3, P, settings)  # no rate limit
        cf_moment = np.asarray(cf.achieved_moment)
        qp_moment = np.asarray(ex.achieved_moment)
        reachable = np.abs(demand) <= authority
        short_cf = reachable & (np.abs(cf_moment - demand) > 1e-6 * authority)
        short_qp = reachable & (np.abs(qp_moment - demand) > 1e-4 * authority)
        out.append({"altitude_m": h, "dynamic_pressure_Pa": pt.dynamic_pressure, "thrust_N": pt.thrust,
                    "authority_Nm": authority, "demand_Nm": demand.tolist(), "closed_form_moment_Nm": cf_moment.tolist(),
                    "qp_moment_Nm": qp_moment.tolist(),
                    "closed_form_delta_e": np.asarray(cf.delta_e).tolist(), "closed_form_phi": np.asarray(cf.phi).tolist(),
                    "qp_delta_e": np.asarray(ex.delta_e).tolist(), "qp_phi": np.asarray(ex.phi).tolist(),
                    "reachable_fraction_closed_form": float(np.mean(~short_cf[reachable])),
                    "reachable_fraction_qp": float(np.mean(~short_qp[reachable])),
                    "closed_form_falls_short_where_qp_meets": int(np.sum(short_cf & ~short_qp))})
    return {"kappa": kappa, "V_mps": V, "elevator_limit_deg": elevator_limit / DEG,
            "nozzle_limit_deg": P.nozzle_limit / DEG, "conditions": out}


def closed_loop_comparison(elevator_limit: float, seed: int = 1, duration: float = 800.0,
                           progress: bool = True, controller: str = "l1", base_scenario: Optional[Scenario] = None,
                           base_options: Optional[SimulationOptions] = None) -> dict:
    """paper-case2 references at kappa = 0 with a reduced elevator limit, closed form vs QP.

    Parameters
    ----------
    elevator_limit : float
        Reduced elevator limit, rad (must still admit the trim, about 0.4 deg).
    seed : int
        Uncertainty seed shared by both runs.
    duration : float
        Simulated time, s.
    progress : bool
        Show progress bars.
    controller : str
        A registered controller (``"l1"`` by default).
    base_scenario, base_options : optional
        The study the comparison starts from (its references, vehicle, aero and controller settings;
        default: paper-case2 and the defaults); the comparison sets kappa = 0, the elevator limit, the
        seed, the duration, the controller and each allocator.
    """
    base = SCENARIOS["paper-case2"] if base_scenario is None else base_scenario
    scenario = dataclasses.replace(base, name="thermal-elevator", duration=duration,
                                   description=f"{base.name} references, kappa = 0, elevator limit "
                                               f"{elevator_limit / DEG:g} deg", runs=(KappaSchedule(0.0),))
    start = SimulationOptions() if base_options is None else base_options
    params = start.params.replace(elevator_limit=elevator_limit)
    results = {}
    for allocator in ("closed-form", "qp"):
        options = dataclasses.replace(start, seed=seed, nominal=False, uncertainty_corner=None, params=params,
                                      controller=dataclasses.replace(start.controller, allocator=allocator),
                                      controller_kind=controller,
                                      kind_settings=start.kind_settings if controller == start.controller_kind else None)
        results[allocator] = simulate_scenario(scenario, options, progress=progress)
    return {"scenario": scenario, "results": results, "params": params}


def osqp_cross_check(result, params: VehicleParams, dt: float) -> dict:
    """Re-solve the QP run's recorded allocation problems with OSQP and compare with the embedded exact solver.

    Parameters
    ----------
    result : ScenarioResult
        A run with ``allocator="qp"``.
    params : VehicleParams
        Its vehicle.
    dt : float
        Controller period, s (the rate-limit step).
    """
    h = result.runs[0].history
    solver = QPAllocator(params, QPAllocatorSettings())
    worst_de = worst_phi = 0.0
    for k in range(len(h["t"])):
        r = solver.allocate(params.pitch_inertia * h["delta_M_c"][k], h["kappa_f"][k], h["model_dynamic_pressure"][k],
                            h["model_thrust"][k], h["delta_e_prev"][k], h["phi_prev"][k], dt)
        if not r.fallback:
            worst_de = max(worst_de, abs(r.delta_e - h["delta_e"][k]))
            worst_phi = max(worst_phi, abs(r.phi - h["phi"][k]))
    return {"problems": int(len(h["t"])), "max_abs_delta_e_difference_rad": worst_de,
            "max_abs_phi_difference_rad": worst_phi, "osqp_fallbacks": solver.fallback_count}


def plot_comparison(open_loop: dict, closed: dict, out_dir) -> dict:
    """Open-loop and closed-loop comparison figures; returns their paths.

    Parameters
    ----------
    open_loop : dict
        From :func:`open_loop_sweep`.
    closed : dict
        From :func:`closed_loop_comparison`.
    out_dir : path
        Output folder.
    """
    plt = pyplot()

    out = Path(out_dir)
    make_folder(out)
    paths = {}
    conds = open_loop["conditions"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8), constrained_layout=True)
    for c, color in zip(conds, plt.rcParams["axes.prop_cycle"].by_key()["color"]):
        d = np.asarray(c["demand_Nm"]) / 1e6
        lbl = f"h = {c['altitude_m'] / 1e3:g} km, q̄ = {c['dynamic_pressure_Pa'] / 1e3:.0f} kPa"
        axes[0].plot(d, np.asarray(c["qp_moment_Nm"]) / 1e6, color=color, lw=1.8, label=f"QP, {lbl}")
        axes[0].plot(d, np.asarray(c["closed_form_moment_Nm"]) / 1e6, color=color, ls="--", lw=1.2,
                     label=f"closed form, {lbl}")
        axes[1].plot(d, np.degrees(c["qp_delta_e"]), color=color, lw=1.8)
        axes[1].plot(d, np.degrees(c["closed_form_delta_e"]), color=color, ls="--", lw=1.2)
        axes[2].plot(d, np.degrees(c["qp_phi"]), color=color, lw=1.8)
        axes[2].plot(d, np.degrees(c["closed_form_phi"]), color=color, ls="--", lw=1.2)
    axes[0].plot(axes[0].get_xlim(), axes[0].get_xlim(), "k:", lw=0.8, label="achieved = demanded")
    axes[0].set(xlabel="demanded ΔM [MN m]", ylabel="achieved ΔM [MN m]", title="(a) achieved moment")
    axes[1].set(xlabel="demanded ΔM [MN m]", ylabel="δ_e [deg]", title="(b) elevator")
    axes[2].set(xlabel="demanded ΔM [MN m]", ylabel="φ [deg]", title="(c) nozzle")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"Open loop: κ = {open_loop['kappa']:g}, elevator limit {open_loop['elevator_limit_deg']:g}°, "
                 f"nozzle limit {open_loop['nozzle_limit_deg']:g}° (solid: QP, dashed: clipped closed form)")
    paths["open_loop_png"] = save_figure(fig, out / "open_loop.png")

    fig, axes = plt.subplots(2, 2, figsize=(14, 7), sharex=True, constrained_layout=True)
    for allocator, res in closed["results"].items():
        h = res.runs[0].history
        status = res.metrics[0]["status"]
        lbl = f"{allocator}" + (f" (diverged at {h['t'][-1]:.0f} s)" if status != "ok" else "")
        axes[0, 0].plot(h["t"], to_deg(h["gamma_error"]), label=lbl)
        axes[0, 1].plot(h["t"], h["V_error"], label=lbl)
        axes[1, 0].plot(h["t"], to_deg(h["delta_e"]), label=lbl)
        axes[1, 1].plot(h["t"], to_deg(h["phi"]), label=lbl)
    lim = to_deg(closed["params"].elevator_limit)
    for y in (-lim, lim):
        axes[1, 0].axhline(y, color="r", ls=":", lw=0.8)
    axes[0, 0].set(ylabel="γ − γ_r [deg]", title="(a) flight-path error")
    axes[0, 1].set(ylabel="V − V_r [m/s]", title="(b) velocity error")
    axes[1, 0].set(ylabel="δ_e [deg]", xlabel="time [s]", title="(c) elevator (dotted: reduced limit)")
    axes[1, 1].set(ylabel="φ [deg]", xlabel="time [s]", title="(d) nozzle")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Closed loop: {closed['scenario'].description}, seed "
                 f"{next(iter(closed['results'].values())).options.seed}")
    paths["closed_loop_png"] = save_figure(fig, out / "closed_loop.png")
    return paths


def run_comparison(out_dir, elevator_limit_deg: float = 0.5, seed: int = 1, duration: float = 800.0,
                   progress: bool = True, controller: str = "l1", base_scenario: Optional[Scenario] = None,
                   base_options: Optional[SimulationOptions] = None) -> dict:
    """Open- and closed-loop comparison; writes ``comparison.json``, ``open_loop.json`` and figures.

    Parameters
    ----------
    out_dir : path
        Output folder.
    elevator_limit_deg : float
        Thermally reduced elevator limit, deg (CLI unit).
    seed : int
        Uncertainty seed of the closed-loop runs.
    duration : float
        Closed-loop simulated time, s.
    progress : bool
        Show progress bars.
    controller : str
        Controller of both closed-loop runs: a registered one (``"l1"`` by default).
    base_scenario, base_options : optional
        The study to start from (see :func:`closed_loop_comparison`; the open-loop sweep uses its vehicle).
    """
    out = Path(out_dir)
    make_folder(out)
    limit = elevator_limit_deg * DEG
    ol = open_loop_sweep(limit, params=VehicleParams() if base_options is None else base_options.params)
    closed = closed_loop_comparison(limit, seed, duration, progress, controller, base_scenario, base_options)
    qp_res = closed["results"]["qp"]
    check = osqp_cross_check(qp_res, closed["params"], qp_res.options.controller.dt)
    entries = []
    for allocator, res in closed["results"].items():
        m = dict(res.metrics[0])
        m["allocator"] = allocator
        # The embedded exact QP has no failure mode; OSQP's fallbacks are counted on the recorded problems.
        m["allocator_fallbacks"] = check["osqp_fallbacks"] if allocator == "qp" else 0
        if allocator == "qp":
            m["osqp_cross_check"] = check
        entries.append(m)
    doc = {"scenario": closed["scenario"].name, "description": closed["scenario"].description, "seed": seed,
           "elevator_limit_deg": elevator_limit_deg, "runs": entries,
           "open_loop_summary": [{k: c[k] for k in ("altitude_m", "dynamic_pressure_Pa", "authority_Nm",
                                                     "reachable_fraction_closed_form", "reachable_fraction_qp",
                                                     "closed_form_falls_short_where_qp_meets")}
                                 for c in ol["conditions"]]}
    write_file(out / "comparison.json", json.dumps(doc, indent=2))
    write_file(out / "open_loop.json", json.dumps(ol))
    paths = plot_comparison(ol, closed, out)
    paths.update({"comparison": out / "comparison.json", "open_loop": out / "open_loop.json"})
    return {"document": doc, "paths": paths}
