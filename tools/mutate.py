#!/usr/bin/env python3
"""Mutation testing of hsv-casadi, standard library only.

Each mutant replaces one exact, unique snippet of one source file (an operator swap, an
off-by-one, swapped arguments, a changed constant, a removed check).  For each mutant the script
writes the mutated file, runs its pytest subset (``-x -q``, with a timeout), restores the file and
records "killed" (a test failed or the subset timed out), "survived" (it passed), "error" (pytest
could not collect or set up the tests: looked at by hand, not scored) or "invalid" (the snippet is
not found exactly once: the list needs updating after a code change).

Usage (from the repository root, with the project's venv active)::

    python tools/mutate.py --list                 # ids, files and descriptions
    python tools/mutate.py                        # run every mutant not yet in the report
    python tools/mutate.py --only model-cq-2V,cli-corner-ignored
    python tools/mutate.py --rerun                # ignore the report, start again

Resumable: the report (default ``results/mutation/report.json``) is rewritten after every mutant,
and mutants already in it are skipped.  A crash mid-mutant leaves ``FILE.mutate-orig`` next to the
mutated file; the next start restores it before doing anything else.  ``--markdown`` prints the
summary table that ``docs/TESTING.md`` records.

Mutants marked ``equivalent`` are believed to change no observable behaviour; they are run like
the others, but the score excludes them: score = killed / (killed + survived non-equivalent).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Fast test subsets per area (seconds each, not the whole suite).
T_MODEL = ("tests/test_model.py", "tests/test_partials.py", "tests/test_linearize.py")
T_L1 = ("tests/test_l1_blocks.py", "tests/test_loop_step.py", "tests/test_controller.py")
T_CTRL = ("tests/test_loop_step.py", "tests/test_controller.py", "tests/test_wiring.py", "tests/test_simulation.py")  # + closed-loop goldens
T_ALLOC = ("tests/test_allocation_closed_form.py", "tests/test_allocation_qp.py")
T_UNC = ("tests/test_uncertainty.py", "tests/test_wiring.py")
T_SIM = ("tests/test_wiring.py", "tests/test_simulation.py")
T_EXPORT = ("tests/test_export.py",)
T_CLI = ("tests/test_cli.py", "tests/test_entry_points.py", "tests/test_wiring.py")


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str
    old: str
    new: str
    description: str
    tests: tuple
    equivalent: str = ""  # why the mutant cannot change behaviour, if it cannot


M = Mutant
MUTANTS: tuple[Mutant, ...] = (
    # --- model: eqs. (1)-(11), (27)-(28)
    M("model-ct-branch-le", "hsv_casadi/model.py", "return ca.if_else(beta < 1, aero.thrust_lean_slope * beta,",
      "return ca.if_else(beta <= 1, aero.thrust_lean_slope * beta,", "C_T fit: rich branch from beta > 1 "
      "(same value, continuous fit; its derivative at beta = 1 is not the documented rich slope)", T_MODEL),
    M("model-slope-branch-flip", "hsv_casadi/model.py",
      "return ca.if_else(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)",
      "return ca.if_else(beta > 1, aero.thrust_lean_slope, aero.thrust_rich_slope)", "dC_T/dbeta branches swapped",
      T_MODEL),
    M("model-slope-always-lean", "hsv_casadi/model.py",
      "return ca.if_else(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)",
      "return aero.thrust_lean_slope + 0 * beta", "dT/dbeta always from the lean branch", T_MODEL),
    M("model-qbar-V", "hsv_casadi/model.py", "dynamic_pressure = 0.5 * rho * V**2", "dynamic_pressure = 0.5 * rho * V",
      "q_bar with V instead of V^2", T_MODEL),
    M("model-cq-2V", "hsv_casadi/model.py", "C_M_q = eps_CMq * q * P.mean_chord / (2 * V)",
      "C_M_q = eps_CMq * q * P.mean_chord / V", "C_M(q) without the factor 1/2", T_MODEL),
    M("model-ce-no-eps", "hsv_casadi/model.py", "c_e = eps_CMde * P.elevator_coefficient",
      "c_e = P.elevator_coefficient", "Table 1 multiplier on c_e dropped", T_MODEL),
    M("model-eps-order", "hsv_casadi/model.py",
      "eps_CL, eps_CD, eps_CMa, eps_CMq, eps_CMde = (p[i] for i in range(NP))",
      "eps_CL, eps_CD, eps_CMq, eps_CMa, eps_CMde = (p[i] for i in range(NP))",
      "multipliers eps_CMa and eps_CMq swapped", T_MODEL),
    M("model-nozzle-cos", "hsv_casadi/model.py", "nozzle_moment = thrust * P.nozzle_arm * ca.sin(phi)",
      "nozzle_moment = thrust * P.nozzle_arm * ca.cos(phi)", "nozzle moment with cos", T_MODEL),
    M("model-vdot-alpha-minus-phi", "hsv_casadi/model.py", "V_dot = (thrust * ca.cos(alpha + phi) - drag)",
      "V_dot = (thrust * ca.cos(alpha - phi) - drag)", "thrust direction alpha - phi", T_MODEL),
    M("model-alphadot-sign", "hsv_casadi/model.py", "alpha_dot = q - gamma_dot", "alpha_dot = q + gamma_dot",
      "alpha_dot sign", T_MODEL),
    M("model-engine-wn", "hsv_casadi/model.py", "- wn**2 * beta + wn**2 * beta_c", "- wn * beta + wn**2 * beta_c",
      "engine stiffness wn instead of wn^2", T_MODEL),
    M("model-gravity-r", "hsv_casadi/model.py", "- mu * ca.sin(gamma) / r**2\n", "- mu * ca.sin(gamma) / r\n",
      "gravity along the path over r, not r^2", T_MODEL),
    M("model-mq-eps-index", "hsv_casadi/model.py", 'p[3] * t["pitch_damping_poly"])',
      'p[2] * t["pitch_damping_poly"])', "M_q with eps_CMa instead of eps_CMq", T_MODEL),
    M("model-sigma-gamma-sign", "hsv_casadi/model.py",
      "sigma_gamma = gamma_dot + T_over_mV * gamma - T_over_mV * theta",
      "sigma_gamma = gamma_dot - T_over_mV * gamma + T_over_mV * theta", "sigma_gamma signs", T_MODEL),
    M("model-sigma-v-const", "hsv_casadi/model.py", "+ 2 * mu * ca.sin(gamma) / r**2 * V_e",
      "+ mu * ca.sin(gamma) / r**2 * V_e", "sigma_V: factor 2 dropped", T_MODEL),
    M("model-mstar-sign", "hsv_casadi/model.py", '(t["C_M_alpha"] + t["C_M_de0"])', '(t["C_M_alpha"] - t["C_M_de0"])',
      "M*: C_M(delta_e = 0) subtracted", T_MODEL),
    # --- L1 laws and loops
    M("l1-proj-quadratic", "hsv_casadi/l1.py", "y * (1.0 - f), y)", "y * (1.0 - f * f), y)",
      "projection: outward update scaled by 1 - f^2", T_L1),
    M("l1-proj-direction", "hsv_casadi/l1.py", "y * z > 0), y * (1.0 - f), y)", "y * z < 0), y * (1.0 - f), y)",
      "projection scales inward instead of outward updates", T_L1),
    M("l1-proj-f-ge", "hsv_casadi/l1.py", "ca.logic_and(f > 0, y * z > 0)", "ca.logic_and(f >= 0, y * z > 0)",
      "projection active from f = 0", T_L1, equivalent="at f = 0 the scaled update y (1 - f) equals y"),
    M("l1-proj-eps", "hsv_casadi/l1.py", "f = ((1.0 + eps) * z * z - 1.0) / eps",
      "f = ((1.0 + eps) * z * z - 1.0) / (1.0 + eps)", "projection: wrong layer normalisation", T_L1),
    M("l1-update-no-sat", "hsv_casadi/l1.py", "return ca.fmin(ca.fmax(theta + step, lo), hi)", "return theta + step",
      "projected update without the saturation safeguard", T_L1),
    M("l1-ffgain-sign", "hsv_casadi/l1.py", "return -1.0 / dc", "return 1.0 / dc", "k_g sign", T_L1),
    M("ctrl-y-sign", "hsv_casadi/controller.py", "y = -ca.mtimes((s[\"x_hat\"] - xm).T, Pb)",
      "y = ca.mtimes((s[\"x_hat\"] - xm).T, Pb)", "adaptation direction sign", T_CTRL),
    M("ctrl-chi-input", "hsv_casadi/controller.py", 'chi = l1.projected_update(s["chi"], y * nrm,',
      'chi = l1.projected_update(s["chi"], y * u_applied,', "chi law regresses on u, not ||x||", T_CTRL),
    M("ctrl-norm-fmin", "hsv_casadi/controller.py", 'nrm = ca.fmax(s["norm"], xnorm)', 'nrm = ca.fmin(s["norm"], xnorm)',
      "truncated norm: running min instead of max", T_CTRL),
    M("ctrl-eta-sigma-sign", "hsv_casadi/controller.py", "eta = omega * u_applied + chi * nrm + sigma",
      "eta = omega * u_applied + chi * nrm - sigma", "eta: sigma subtracted", T_CTRL),
    M("ctrl-kg-sign", "hsv_casadi/controller.py", "ca.mtimes(Bd_D, eta - k_g * r)", "ca.mtimes(Bd_D, eta + k_g * r)",
      "reference enters D(s) with the wrong sign", T_CTRL),
    M("ctrl-throttle-clip", "hsv_casadi/controller.py",
      "beta_c = ca.fmin(ca.fmax(beta_c_raw, params.throttle_min), params.throttle_max)", "beta_c = beta_c_raw",
      "throttle command not clipped", T_CTRL),
    # --- allocation
    M("alloc-cf-share", "allocation/closed_form.py", "elevator_share = (1 - kappa) * dM", "elevator_share = kappa * dM",
      "eq. (35): elevator gets kappa", T_ALLOC),
    M("alloc-cf-no-phi-clip", "allocation/closed_form.py",
      "phi = ca.fmin(ca.fmax(phi_raw, -P.nozzle_limit), P.nozzle_limit)", "phi = phi_raw",
      "nozzle not clipped to its limit", T_ALLOC),
    M("alloc-cf-guard-ge", "allocation/closed_form.py", "has_elevator = effectiveness > G.min_elevator_effectiveness",
      "has_elevator = effectiveness >= G.min_elevator_effectiveness", "elevator guard inclusive", T_ALLOC,
      equivalent="differs only at q_bar S c_bar c_e == 1e-6 N m/rad exactly, where both branches give a "
                 "deflection within 1e-6 N m of the same moment; no test input hits the guard exactly"),
    M("alloc-cf-sat-flag", "allocation/closed_form.py", "ca.fabs(de_raw) > P.elevator_limit, ca.fabs(elevator_share) > 0)",
      "ca.fabs(de_raw) > 2 * P.elevator_limit, ca.fabs(elevator_share) > 0)", "elevator flag at twice the limit", T_ALLOC),
    M("alloc-delivered-cos", "allocation/closed_form.py", "+ thrust * params.nozzle_arm * sin(phi))",
      "+ thrust * params.nozzle_arm * cos(phi))", "delivered moment with cos(phi)", T_ALLOC),
    M("alloc-qp-rate-box", "allocation/qp.py", "hi = ops.fmax(ops.fmin(limit, prev + rate * dt), -limit)",
      "hi = ops.fmax(ops.fmin(limit, prev + rate * 2 * dt), -limit)", "upper rate bound twice the rate", T_ALLOC),
    M("alloc-qp-de-star", "allocation/qp.py", "de_star = ops.where(has_e, (1.0 - kappa) * delta_M",
      "de_star = ops.where(has_e, kappa * delta_M", "QP preferred elevator share kappa", T_ALLOC),
    M("alloc-qp-bound-tol", "allocation/qp.py", "_BOUND_TOL = 1e-9", "_BOUND_TOL = 1e-3",
      "bound tolerance 1e-3 of the limit", T_ALLOC),
    M("alloc-qp-kkt-select", "allocation/qp.py", "better = v < best_v", "better = v > best_v",
      "active-set selection picks the worst candidate", T_ALLOC),
    M("alloc-osqp-no-repair", "allocation/osqp_allocator.py", "            if not verified:", "            if False:",
      "OSQP answer accepted without the KKT check", T_ALLOC),
    M("alloc-osqp-snap", "allocation/osqp_allocator.py",
      "de = p.de_lo if de <= p.de_lo + tol_e else p.de_hi if de >= p.de_hi - tol_e else de",
      "de = p.de_lo if de <= p.de_lo - tol_e else p.de_hi if de >= p.de_hi + tol_e else de",
      "OSQP elevator not snapped to its bound", T_ALLOC),
    # --- uncertainty and scenario wiring
    M("unc-shared-stream", "sims/uncertainty.py", "w = rng.standard_normal((n, 2, NP))",
      "w = np.repeat(rng.standard_normal((n, 2, 1)), NP, axis=2)", "one noise stream for all five multipliers", T_UNC),
    M("unc-sigma-nsigma", "sims/uncertainty.py", "return (self.upper - self.lower) / (2.0 * self.n_sigma)",
      "return (self.upper - self.lower) / self.n_sigma", "sigma twice as large", T_UNC),
    M("unc-T-tau", "sims/uncertainty.py", "T = tau / 2.0", "T = tau", "lag time constant = tau", T_UNC),
    M("unc-no-stationary-start", "sims/uncertainty.py", 'e[0] = np.einsum("ij,jn->in", L0, w[0])', "e[0] = e[0]",
      "process not started from its stationary distribution", T_UNC),
    M("unc-drive-off-by-one", "sims/uncertainty.py", "drive[1:] += Ad[1, 0] * x1[:-1]", "drive[1:] += Ad[1, 0] * x1[1:]",
      "second lag driven by x1 one step late", T_UNC),
    M("unc-no-clip", "sims/uncertainty.py",
      "return t, np.clip(settings.mean + x2 * settings.sigma, settings.lower, settings.upper)",
      "return t, settings.mean + x2 * settings.sigma", "multipliers not clipped to Table 1", T_UNC),
    M("unc-corners-reversed", "sims/uncertainty.py", "return np.array(list(itertools.product(*settings.bounds)))",
      "return np.array(list(itertools.product(*settings.bounds[::-1])))[:, ::-1]",
      "corners with the last multiplier slowest", T_UNC),
    M("scn-reversed-stack", "sims/scenarios.py", "for j in range(p_u.shape[1])", "for j in reversed(range(p_u.shape[1]))",
      "multipliers fed to the plant in reversed order", T_SIM),
    M("scn-corner-off-by-one", "sims/scenarios.py", "corners(options.uncertainty)[options.uncertainty_corner]",
      "corners(options.uncertainty)[options.uncertainty_corner - 1]", "--corner K runs corner K - 1", T_SIM),
    M("scn-nominal-ignored", "sims/scenarios.py", "    if options.nominal:\n        values = np.ones_like(values)",
      "    if False:\n        values = np.ones_like(values)", "nominal flag ignored", T_SIM),
    M("scn-time-off-by-one", "sims/scenarios.py", "t = np.arange(start, stop) * dt", "t = np.arange(start + 1, stop + 1) * dt",
      "commands and multipliers one step early", T_SIM),
    M("cl-p-reversed", "sims/closed_loop.py", "p = w[3:]", "p = w[3:][::-1]",
      "closed loop passes the multipliers reversed", T_SIM),
    M("cl-substeps-ignored", "sims/closed_loop.py", "plant = plant_step_function(controller.params, controller.aero, dt, substeps)",
      "plant = plant_step_function(controller.params, controller.aero, dt, 1)", "substeps ignored", T_SIM),
    # --- export
    M("export-allocate-swap", "hsv_casadi/export.py", "arg_[2] = &dynamic_pressure, arg_[3] = &thrust),",
      "arg_[2] = &thrust, arg_[3] = &dynamic_pressure),", "hsv_allocate with q_bar and T swapped", T_EXPORT),
    M("export-plant-step-fn", "hsv_casadi/export.py", "HSV_CALL(hsv_plant_rk4, (arg_[0] = x, arg_[1] = u, arg_[2] = p)",
      "HSV_CALL(hsv_plant_rk4, (arg_[0] = x, arg_[1] = u, arg_[2] = u)", "hsv_plant_step passes u as p", T_EXPORT),
    M("export-main-p", "hsv_casadi/export.py", "const double p[HSV_NP] = {{1.0, 1.0, 1.0, 1.0, 1.0}};",
      "const double p[HSV_NP] = {{1.0, 1.0, 1.0, 1.0, 1.05}};", "example main.c not nominal", T_EXPORT),
    # --- CLI
    M("cli-corner-ignored", "hsv_casadi/cli.py", "uncertainty_corner=args.corner", "uncertainty_corner=None",
      "hsv simulate --corner ignored", T_CLI),
    M("cli-duration-check", "hsv_casadi/cli.py", "if not 0 < args.duration <= 1e5:", "if False:",
      "--duration range check removed", T_CLI),
    M("cli-seed-ignored", "hsv_casadi/cli.py", "options = SimulationOptions(seed=args.seed,",
      "options = SimulationOptions(seed=1,", "--seed ignored", T_CLI),
    M("cli-exit-code", "hsv_casadi/cli.py", "        return 2\n", "        return 1\n", "usage error exits 1", T_CLI),
    M("cli-stderr", "hsv_casadi/cli.py", 'print(f"hsv {args.command}: error: {msg}", file=sys.stderr)',
      'print(f"hsv {args.command}: error: {msg}", file=sys.stdout)', "error printed on stdout", T_CLI),
    M("cli-set-name-check", "hsv_casadi/cli.py", "if name not in field_names(VehicleParams):", "if False:",
      "--set accepts unknown names", T_CLI),
    M("cli-gamma-radians", "hsv_casadi/cli.py", "trim(args.V, args.h, math.radians(args.gamma_deg), args.kappa,",
      "trim(args.V, args.h, args.gamma_deg, args.kappa,", "--gamma-deg passed as radians", T_CLI),
    M("cli-substeps-check", "hsv_casadi/cli.py", "if not (1 <= args.substeps <= 100):", "if False:",
      "CLI --substeps range check removed", T_CLI),
)


def _report_path(arg) -> Path:
    return Path(arg) if arg else ROOT / "results" / "mutation" / "report.json"


def _restore_leftovers() -> None:
    for m in {m.file for m in MUTANTS}:
        backup = ROOT / (m + ".mutate-orig")
        if backup.exists():
            os.replace(backup, ROOT / m)
            print(f"restored {m} from an interrupted run", file=sys.stderr)


def run_mutant(m: Mutant, timeout: float, tests) -> dict:
    path = ROOT / m.file
    original = path.read_text()
    if original.count(m.old) != 1:
        return {"status": "invalid", "detail": f"snippet found {original.count(m.old)} times"}
    backup = ROOT / (m.file + ".mutate-orig")
    backup.write_text(original)
    t0 = time.perf_counter()
    try:
        path.write_text(original.replace(m.old, m.new))
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *(tests or m.tests)]
        try:
            r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
            status = "survived" if r.returncode == 0 else "killed"
            lines = [ln for ln in r.stdout.splitlines() if ln.startswith("FAILED") or ln.startswith("ERROR")]
            detail = lines[0] if lines else (r.stdout.strip().splitlines() or [""])[-1]
            if lines and lines[0].startswith("ERROR"):  # a collection/setup error: keep why
                status = "error"
                detail += " | " + " / ".join((r.stdout + r.stderr).strip().splitlines()[-6:])
        except subprocess.TimeoutExpired:
            status, detail = "killed", f"timeout after {timeout:g} s"
    finally:
        path.write_text(original)
        backup.unlink()
    return {"status": status, "detail": detail[:300], "seconds": round(time.perf_counter() - t0, 1)}


def summary(results: dict) -> dict:
    by_id = {m.id: m for m in MUTANTS}
    done = [(by_id[i], r) for i, r in results.items() if i in by_id and r["status"] in ("killed", "survived")]
    killed = sum(r["status"] == "killed" for _, r in done)
    survived = [m.id for m, r in done if r["status"] == "survived" and not m.equivalent]
    equivalent = [m.id for m, r in done if r["status"] == "survived" and m.equivalent]
    denominator = killed + len(survived)
    return {"run": len(done), "killed": killed, "survived_non_equivalent": survived,
            "survived_equivalent": equivalent,
            "score": killed / denominator if denominator else None}


def markdown(results: dict) -> str:
    rows = ["| mutant | file | change | result |", "|---|---|---|---|"]
    for m in MUTANTS:
        r = results.get(m.id)
        if r:
            note = r["status"] + (f" (equivalent: {m.equivalent})" if m.equivalent and r["status"] == "survived" else "")
            rows.append(f"| `{m.id}` | `{m.file}` | {m.description} | {note} |")
    s = summary(results)
    score = "n/a" if s["score"] is None else f"{100 * s['score']:.1f} %"
    rows.append("")
    rows.append(f"{s['run']} mutants run, {s['killed']} killed, {len(s['survived_equivalent'])} equivalent survivors, "
                f"{len(s['survived_non_equivalent'])} non-equivalent survivors; score {score}")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", action="append", default=[], metavar="ID[,ID...]", help="run only these mutants")
    ap.add_argument("--rerun", action="store_true", help="run again even if in the report (all, or the --only ones)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per pytest run (default 600)")
    ap.add_argument("--tests", nargs="+", help="pytest arguments replacing every mutant's own subset")
    ap.add_argument("--report", help="JSON report (default results/mutation/report.json)")
    ap.add_argument("--markdown", action="store_true", help="print the report as a Markdown table and exit")
    args = ap.parse_args(argv)

    ids = [i for group in args.only for i in group.split(",") if i]
    unknown = sorted(set(ids) - {m.id for m in MUTANTS})
    if unknown:
        print(f"mutate: error: unknown mutant id(s) {', '.join(unknown)}; see --list", file=sys.stderr)
        return 2
    if not (args.timeout > 0):
        print(f"mutate: error: --timeout must be > 0 s, got {args.timeout:g}", file=sys.stderr)
        return 2
    selected = [m for m in MUTANTS if not ids or m.id in ids]
    if args.list:
        for m in selected:
            print(f"{m.id:<28} {m.file:<30} {m.description}" + (" [equivalent]" if m.equivalent else ""))
        return 0

    report = _report_path(args.report)
    results = {} if not report.exists() else json.loads(report.read_text())
    if args.rerun:  # all, or only the selected ones
        results = {} if not ids else {k: v for k, v in results.items() if k not in ids}
    if args.markdown:
        print(markdown(results))
        return 0
    _restore_leftovers()
    report.parent.mkdir(parents=True, exist_ok=True)
    todo = [m for m in selected if m.id not in results]
    for n, m in enumerate(todo, 1):
        r = run_mutant(m, args.timeout, args.tests)
        results[m.id] = r
        tmp = report.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        os.replace(tmp, report)
        print(f"[{n}/{len(todo)}] {m.id}: {r['status']} ({r.get('seconds', 0)} s) {r['detail']}", flush=True)
    s = summary(results)
    print(json.dumps(s, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
