#!/usr/bin/env python3
"""Mutation testing of hsv-casadi, standard library only.

Each mutant replaces one exact, unique snippet of one source file (an operator swap, an
off-by-one, swapped arguments, a changed constant, a removed check).  For each mutant the script
writes the mutated file, runs its pytest subset (``-x -q``, with a timeout), restores the file and
records "killed" (a test failed or the subset timed out), "survived" (it passed), "error" (pytest
could not collect or set up the tests: looked at by hand, not scored).  A mutant whose file is missing
or whose snippet is not found exactly once is an error before anything runs: the script lists every
such mutant and exits 2 (the list needs updating after a code change; nothing is skipped silently).

Usage (from the repository root, with the project's venv active)::

    python tools/mutate.py --list                 # ids, files and descriptions
    python tools/mutate.py                        # run every mutant not yet in the report
    python tools/mutate.py --only model-cq-2V,cli-corner-ignored   # these, in this order
    python tools/mutate.py --rerun                # ignore the report, start again (or --only ... --rerun)

Resumable: the report (default ``results/mutation/report.json``) is rewritten after every mutant,
and mutants already in it are skipped.  A crash mid-mutant leaves ``FILE.mutate-orig`` next to the
mutated file; the next run restores it before doing anything else (SIGTERM restores at once).
One run at a time: ``.mutate.lock`` holds the running pid, and ``--list`` / ``--markdown`` never
touch the tree.  ``--markdown`` prints the
summary table that ``docs/TESTING.md`` records.

Mutants marked ``equivalent`` are believed to change no observable behaviour; they are run like
the others, but the score excludes them: score = killed / (killed + survived non-equivalent).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Test subsets per area: the files whose tests should catch a mutant there, fastest-failing first
# (pytest -x stops at the first failure, so a killed mutant costs only its first failing test).
T_MODEL = ("tests/test_partials.py", "tests/test_model.py", "tests/test_linearize.py")
T_EFF = ("tests/test_allocation_closed_form.py", "tests/test_allocation_qp.py", "tests/test_partials.py",
         "tests/test_model.py")
T_L1 = ("tests/test_l1_blocks.py", "tests/test_loop_step.py", "tests/test_controller.py")
T_LOOP = ("tests/test_loop_step.py", "tests/test_controller.py", "tests/test_wiring.py", "tests/test_simulation.py")
T_FLAGS = ("tests/test_flag_wiring.py",)  # flags and settings reaching the code (fast)
T_CTRL = T_FLAGS + ("tests/test_controller.py", "tests/test_loop_step.py", "tests/test_wiring.py", "tests/test_simulation.py")
T_CTRL_QP = ("tests/test_compare_allocation.py",) + T_CTRL
T_ALLOC = ("tests/test_allocation_closed_form.py", "tests/test_allocation_qp.py")
T_UNC = ("tests/test_uncertainty.py", "tests/test_wiring.py")
T_SIM = ("tests/test_plant_step.py", "tests/test_wiring.py", "tests/test_simulation.py")
T_EXPORT = ("tests/test_export.py",)
T_FMU = ("tests/test_fmu.py",)
T_CLI = T_FLAGS + ("tests/test_cli.py", "tests/test_cli_errors.py", "tests/test_entry_points.py",
         "tests/test_cli_entry_points.py", "tests/test_wiring.py")
T_CLI_SIM = T_CLI + ("tests/test_simulation.py",)
T_CLI_MISC = T_FLAGS + ("tests/test_cli_errors.py", "tests/test_cli.py", "tests/test_cli_fuzz.py", "tests/test_entry_points.py",
              "tests/test_fmu.py::test_cli_bad_inputs_are_one_line_exit_2")
T_MC = T_FLAGS + ("tests/test_montecarlo.py", "tests/test_cli_entry_points.py")

MODEL = "hsv_casadi/core/model.py"
EFF = "hsv_casadi/core/effectiveness.py"
L1 = "hsv_casadi/control/l1.py"
LOOP = "hsv_casadi/control/loop.py"
CTRL = "hsv_casadi/control/controller.py"
LTI = "hsv_casadi/core/lti.py"
CF = "allocation/closed_form.py"
QP = "allocation/qp.py"
OSQP = "allocation/osqp_allocator.py"
UNC = "sims/uncertainty.py"
SCN = "sims/scenarios.py"
CL = "hsv_casadi/control/closed_loop_function.py"
PLANT = "hsv_casadi/core/plant_step.py"
UNCERTAIN = "hsv_casadi/core/uncertain.py"
API_C = "hsv_casadi/export/templates/hsv_api.c.in"
MAIN_C = "hsv_casadi/export/templates/main.c.in"
CLIB = "hsv_casadi/export/c_library.py"
FMU = "hsv_casadi/export/fmu.py"
CLI = "hsv_casadi/cli/main.py"
BOUNDARY = "hsv_casadi/cli/boundary.py"
GUARDS = "hsv_casadi/cli/guards.py"
MC = "hsv_casadi/cli/montecarlo.py"
STUDY_ARGS = "hsv_casadi/cli/study_args.py"
EXO = "sims/exogenous.py"
PARAMS = "hsv_casadi/core/params.py"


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
    # --- model: eqs. (1)-(11), (27)-(28), and the effectiveness model (2)-(5)
    M("model-ct-branch-le", EFF, "return ca.if_else(beta < 1, aero.thrust_lean_slope * beta,",
      "return ca.if_else(beta <= 1, aero.thrust_lean_slope * beta,", "C_T fit: rich branch from beta > 1 "
      "(same value, continuous fit; its derivative at beta = 1 is not the documented rich slope)", T_MODEL),
    M("model-slope-branch-flip", EFF, "return ca.if_else(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)",
      "return ca.if_else(beta > 1, aero.thrust_lean_slope, aero.thrust_rich_slope)", "dC_T/dbeta branches swapped",
      T_MODEL),
    M("model-slope-always-lean", EFF, "return ca.if_else(beta < 1, aero.thrust_lean_slope, aero.thrust_rich_slope)",
      "return aero.thrust_lean_slope + 0 * beta", "dT/dbeta always from the lean branch", T_MODEL),
    M("model-qbar-V", MODEL, "dynamic_pressure = 0.5 * rho * V**2", "dynamic_pressure = 0.5 * rho * V",
      "q_bar with V instead of V^2", T_MODEL),
    M("model-cq-2V", MODEL, 'C_M_q = _scaled(eps, "C_M_q", q) * P.mean_chord / (2 * V)',
      'C_M_q = _scaled(eps, "C_M_q", q) * P.mean_chord / V', "C_M(q) without the factor 1/2", T_MODEL),
    M("model-ce-no-eps", MODEL, 'c_e = _scaled(eps, "c_e", P.elevator_coefficient)',
      "c_e = P.elevator_coefficient", "Table 1 multiplier on c_e dropped", T_MODEL),
    M("model-eps-order", UNCERTAIN,
      'UncertainParameter("eps_CM_alpha", "C_M_alpha",', 'UncertainParameter("eps_CM_alpha", "C_M_q",',
      "eps_CMa applied to C_M(q) (C_M(alpha) left at 1)", T_MODEL),
    M("model-lift-eps", MODEL, 'C_L = _scaled(eps, "C_L", A.lift_alpha) * alpha',
      'C_L = _scaled(eps, "C_D", A.lift_alpha) * alpha', "lift scaled by the drag multiplier", T_MODEL),
    M("model-ct-eps-on-drag", MODEL, 'C_T = _scaled(eps, "C_T", thrust_coefficient(beta, A))',
      'C_T = _scaled(eps, "C_D", thrust_coefficient(beta, A))', "eps_CT ignored, thrust scaled by the drag multiplier",
      ("tests/test_uncertain_registry.py",)),
    M("model-nozzle-cos", MODEL, "nozzle_moment = thrust * P.nozzle_arm * ca.sin(phi)",
      "nozzle_moment = thrust * P.nozzle_arm * ca.cos(phi)", "nozzle moment with cos", T_MODEL),
    M("model-vdot-alpha-minus-phi", MODEL, "V_dot = (thrust * ca.cos(alpha + phi) - drag)",
      "V_dot = (thrust * ca.cos(alpha - phi) - drag)", "thrust direction alpha - phi in V_dot", T_MODEL),
    M("model-gammadot-alpha-minus-phi", MODEL, "gamma_dot = (lift + thrust * ca.sin(alpha + phi))",
      "gamma_dot = (lift + thrust * ca.sin(alpha - phi))", "thrust direction alpha - phi in gamma_dot", T_MODEL),
    M("model-alphadot-sign", MODEL, "alpha_dot = q - gamma_dot", "alpha_dot = q + gamma_dot",
      "alpha_dot sign", T_MODEL),
    M("model-engine-wn", MODEL, "- wn**2 * beta + wn**2 * beta_c", "- wn * beta + wn**2 * beta_c",
      "engine stiffness wn instead of wn^2", T_MODEL),
    M("model-gravity-r", MODEL, "- mu * ca.sin(gamma) / r**2\n", "- mu * ca.sin(gamma) / r\n",
      "gravity along the path over r, not r^2", T_MODEL),
    M("model-radius-no-h", MODEL, "r = h + P.earth_radius", "r = P.earth_radius + 0 * h",
      "radius without the altitude", T_MODEL),
    M("model-output-index", MODEL, "ca.vertcat(x[0], x[3])], [\"x\"], [\"y\"])",
      "ca.vertcat(x[0], x[2])], [\"x\"], [\"y\"])", "output y = [V, alpha] instead of [V, gamma]", T_MODEL),
    M("model-mq-eps-index", MODEL, 'M_q = M_q * t["eps"]["C_M_q"]',
      'M_q = M_q * t["eps"]["C_M_alpha"]', "M_q with eps_CMa instead of eps_CMq", T_MODEL),
    M("model-sigma-gamma-sign", MODEL,
      "sigma_gamma = gamma_dot + T_over_mV * gamma - T_over_mV * theta",
      "sigma_gamma = gamma_dot - T_over_mV * gamma + T_over_mV * theta", "sigma_gamma signs", T_MODEL),
    M("model-sigma-v-const", MODEL, "+ 2 * mu * ca.sin(gamma) / r**2 * V_e",
      "+ mu * ca.sin(gamma) / r**2 * V_e", "sigma_V: factor 2 dropped", T_MODEL),
    M("model-mstar-sign", MODEL, '(t["C_M_alpha"] + t["C_M_de0"])', '(t["C_M_alpha"] - t["C_M_de0"])',
      "M*: C_M(delta_e = 0) subtracted", T_MODEL),
    M("eff-ct-numpy-branch", EFF, "return np.where(beta < 1, aero.thrust_lean_slope * beta,",
      "return np.where(beta < 10, aero.thrust_lean_slope * beta,",
      "numeric C_T fit: lean branch up to beta = 10", T_EFF + ("tests/test_trim.py",)),
    M("eff-elevator-no-ce", EFF,
      "return dynamic_pressure * params.reference_area * params.mean_chord * params.elevator_coefficient",
      "return dynamic_pressure * params.reference_area * params.mean_chord",
      "elevator effectiveness without c_e", T_EFF),
    M("eff-delivered-cos", EFF, "sin = ca.sin if _is_symbolic(phi) else np.sin",
      "sin = ca.cos if _is_symbolic(phi) else np.cos", "delivered moment with cos(phi)", T_EFF),
    M("eff-density-scale", EFF, "exp(-h / params.density_scale_height)",
      "exp(-h / (2 * params.density_scale_height))", "density scale height doubled", T_EFF),
    # --- L1 laws (15), (24), (31) and the loop steps
    M("l1-proj-quadratic", L1, "y * (1.0 - f), y)", "y * (1.0 - f * f), y)",
      "projection: outward update scaled by 1 - f^2", T_L1),
    M("l1-proj-direction", L1, "y * z > 0), y * (1.0 - f), y)", "y * z < 0), y * (1.0 - f), y)",
      "projection scales inward instead of outward updates", T_L1),
    M("l1-proj-f-ge", L1, "ca.logic_and(f > 0, y * z > 0)", "ca.logic_and(f >= 0, y * z > 0)",
      "projection active from f = 0", T_L1, equivalent="at f = 0 the scaled update y (1 - f) equals y"),
    M("l1-proj-eps", L1, "f = ((1.0 + eps) * z * z - 1.0) / eps",
      "f = ((1.0 + eps) * z * z - 1.0) / (1.0 + eps)", "projection: wrong layer normalisation", T_L1),
    M("l1-proj-centre", L1, "centre = 0.5 * hi + 0.5 * lo", "centre = 0.5 * hi - 0.5 * lo",
      "projection centred on (hi - lo) / 2", T_L1),
    M("l1-update-no-sat", L1, "return ca.fmin(ca.fmax(theta + step, lo), hi)", "return theta + step",
      "projected update without the saturation safeguard", T_L1),
    M("l1-ffgain-sign", LTI, "return -1.0 / dc", "return 1.0 / dc", "k_g sign", T_L1),
    M("loop-y-sign", LOOP, "y = -ca.mtimes((s[\"x_hat\"] - xm).T, Pb)",
      "y = ca.mtimes((s[\"x_hat\"] - xm).T, Pb)", "adaptation direction sign", T_LOOP),
    M("loop-chi-input", LOOP, 'chi = l1.projected_update(s["chi"], y * nrm,',
      'chi = l1.projected_update(s["chi"], y * u_applied,', "chi law regresses on u, not ||x||", T_LOOP),
    M("loop-omega-bounds", LOOP, "y * u_applied, G, dt, B.omega, eps)", "y * u_applied, G, dt, B.sigma, eps)",
      "omega_hat projected onto the sigma bounds", T_LOOP),
    M("loop-norm-fmin", LOOP, 'nrm = ca.fmax(s["norm"], xnorm)', 'nrm = ca.fmin(s["norm"], xnorm)',
      "truncated norm: running min instead of max", T_LOOP),
    M("loop-norm-flag-ignored", LOOP, 'nrm = ca.fmax(s["norm"], xnorm) if norm == "truncated" else xnorm',
      'nrm = ca.fmax(s["norm"], xnorm)', "norm='instantaneous' silently ignored", T_LOOP),
    M("loop-eta-sigma-sign", LOOP, "eta = omega * u_applied + chi * nrm + sigma",
      "eta = omega * u_applied + chi * nrm - sigma", "eta: sigma subtracted", T_LOOP),
    M("loop-kg-sign", LOOP, "ca.mtimes(Bd_D, eta - k_g * r)", "ca.mtimes(Bd_D, eta + k_g * r)",
      "reference enters D(s) with the wrong sign", T_LOOP),
    M("loop-predictor-old-eta", LOOP, 'ca.mtimes(Bd_p, eta),  # predictor',
      'ca.mtimes(Bd_p, s["omega"] * u_applied + s["chi"] * nrm + s["sigma"]),  # predictor',
      "predictor driven by the previous estimates (plain forward Euler)", T_LOOP),
    M("ctrl-throttle-clip", CTRL,
      "beta_c = ca.fmin(ca.fmax(beta_c_raw, params.throttle_min), params.throttle_max)", "beta_c = beta_c_raw",
      "throttle command not clipped", T_CTRL),
    M("ctrl-sat-throttle-flag", CTRL, "sat_throttle=ca.if_else(beta_c != beta_c_raw, 1.0, 0.0)",
      "sat_throttle=ca.if_else(beta_c != beta_c_raw, 0.0, 0.0)", "throttle saturation never flagged", T_CTRL),
    M("ctrl-moment-inertia", CTRL, "delta_M = params.pitch_inertia * delta_M_c  # (34)",
      "delta_M = delta_M_c  # (34)", "eq. (34): Delta M without I_yy", T_CTRL),
    M("ctrl-kappa-unfiltered", CTRL, "(delta_M, fe.kappa_f, qbar, T)  # (35)", "(delta_M, fe.kappa_c, qbar, T)  # (35)",
      "allocation with the unfiltered kappa command", T_CTRL),
    M("ctrl-qp-prev-swap", CTRL, "delta_M, fe.kappa_f, qbar, T, prev[0], prev[1], settings.dt)",
      "delta_M, fe.kappa_f, qbar, T, prev[1], prev[0], settings.dt)",
      "QP allocator: previous delta_e and phi swapped", T_CTRL_QP),
    M("ctrl-adaptation-input-ignored", CTRL, 'applied = settings.adaptation_input == "applied"', "applied = True",
      "adaptation_input='commanded' silently ignored", T_CTRL),
    M("ctrl-velocity-reference-ignored", CTRL,
      'v_ref = 0.0 if settings.velocity_reference == "error" else fe.V_r', "v_ref = 0.0",
      "velocity_reference='literal' silently ignored", T_CTRL),
    M("ctrl-pitch-state", CTRL, "ca.vertcat(alpha + gamma, q), theta_c,", "ca.vertcat(alpha, q), theta_c,",
      "pitch loop measures alpha instead of theta", T_CTRL),
    M("ctrl-init-omega-index", CTRL, "J[3, 2] / S.flight_path.b[0]", "J[3, 3] / S.flight_path.b[0]",
      "initial flight-path omega_hat from dgamma_dot/dgamma", T_CTRL),
    M("ctrl-init-alloc-prev", CTRL, 'parts["alloc_prev"] = u0[1:3]', 'parts["alloc_prev"] = u0[0:2]',
      "QP rate state starts from [beta_c, delta_e]", T_CTRL_QP),
    M("ctrl-aux-prev-swap", CTRL, 'act["prev"][0], act["prev"][1])', 'act["prev"][1], act["prev"][0])',
      "aux delta_e_prev and phi_prev swapped", T_CTRL_QP),
    # --- allocation: closed form (35), exact QP, OSQP allocator
    M("alloc-cf-share", CF, "elevator_share = (1 - kappa) * dM", "elevator_share = kappa * dM",
      "eq. (35): elevator gets kappa", T_ALLOC),
    M("alloc-cf-nozzle-share", CF, "nozzle_share = kappa * dM", "nozzle_share = (1 - kappa) * dM",
      "eq. (35): nozzle gets 1 - kappa", T_ALLOC),
    M("alloc-cf-no-phi-clip", CF, "phi = ca.fmin(ca.fmax(phi_raw, -P.nozzle_limit), P.nozzle_limit)",
      "phi = phi_raw", "nozzle not clipped to its limit", T_ALLOC),
    M("alloc-cf-no-de-clip", CF, "de = ca.fmin(ca.fmax(de_raw, -P.elevator_limit), P.elevator_limit)",
      "de = ca.fmin(de_raw, P.elevator_limit)", "elevator not clipped at its lower limit", T_ALLOC),
    M("alloc-cf-guard-ge", CF, "has_elevator = effectiveness > G.min_elevator_effectiveness",
      "has_elevator = effectiveness >= G.min_elevator_effectiveness", "elevator guard inclusive",
      ("tests/test_allocation_guard_boundary.py",) + T_ALLOC),  # not equivalent (issue 21): differs at E == guard
    M("alloc-cf-sat-flag", CF, "ca.fabs(de_raw) > P.elevator_limit, ca.fabs(elevator_share) > 0)",
      "ca.fabs(de_raw) > 2 * P.elevator_limit, ca.fabs(elevator_share) > 0)", "elevator flag at twice the limit",
      T_ALLOC),
    M("alloc-cf-zero-thrust-flag", CF, "ca.fabs(phi_raw) > P.nozzle_limit, ca.fabs(nozzle_share) > 0)",
      "ca.fabs(phi_raw) > P.nozzle_limit, 0.0)", "nozzle flag not set when T = 0 and a share is asked", T_ALLOC),
    M("alloc-cf-args-swap", CF, "rows = [a.reshape(1, -1) for a in (dM, k, qbar, T)]",
      "rows = [a.reshape(1, -1) for a in (dM, k, T, qbar)]", "allocate(): q_bar and T swapped", T_ALLOC),
    M("alloc-cf-flags-swap", CF, "sat_e > 0.5, sat_n > 0.5, np.abs(s_raw) > 1.0",
      "sat_n > 0.5, sat_e > 0.5, np.abs(s_raw) > 1.0", "allocate(): saturation flags swapped", T_ALLOC),
    M("alloc-qp-rate-box", QP, "hi = ops.fmax(ops.fmin(limit, prev + rate * dt), -limit)",
      "hi = ops.fmax(ops.fmin(limit, prev + rate * 2 * dt), -limit)", "upper rate bound twice the rate", T_ALLOC),
    M("alloc-qp-rate-box-unclipped", QP, "lo = ops.fmin(ops.fmax(-limit, prev - rate * dt), limit)",
      "lo = ops.fmax(-limit, prev - rate * dt)", "lower rate bound not clipped into the position box", T_ALLOC),
    M("alloc-qp-rate-ignored", QP, "    if math.isinf(rate):", "    if True:", "rate limits silently ignored",
      T_ALLOC),
    M("alloc-qp-de-star", QP, "de_star = ops.where(has_e, (1.0 - kappa) * delta_M",
      "de_star = ops.where(has_e, kappa * delta_M", "QP preferred elevator share kappa", T_ALLOC),
    M("alloc-qp-s-star", QP, "s_star = ops.where(has_n, kappa * delta_M", "s_star = ops.where(has_n, (1.0 - kappa) * delta_M",
      "QP preferred nozzle share 1 - kappa", T_ALLOC),
    M("alloc-qp-bound-tol", QP, "_BOUND_TOL = 1e-9", "_BOUND_TOL = 1e-3",
      "bound tolerance 1e-3 of the limit", T_ALLOC),
    M("alloc-qp-inside", QP, "inside = ops.and_(ops.and_(de_u >= p.de_lo, de_u <= p.de_hi), ops.and_(s_u >= p.s_lo, s_u <= p.s_hi))",
      "inside = ops.and_(de_u >= p.de_lo, de_u <= p.de_hi)", "unconstrained point taken with s outside its box",
      T_ALLOC),
    M("alloc-qp-kkt-select", QP, "better = v < best_v", "better = v > best_v",
      "active-set selection picks the worst candidate", T_ALLOC),
    M("alloc-qp-command-swap", QP, "_command(_CA, C, p, de, s, args[2], args[3])",
      "_command(_CA, C, p, de, s, args[3], args[2])", "QP Function: achieved moment with q_bar and T swapped",
      T_ALLOC),
    M("alloc-qp-flags-swap", QP, "[de, phi, achieved, ca.if_else(sat_e, 1.0, 0.0), ca.if_else(sat_n, 1.0, 0.0)]",
      "[de, phi, achieved, ca.if_else(sat_n, 1.0, 0.0), ca.if_else(sat_e, 1.0, 0.0)]",
      "QP Function: saturation flags swapped", T_ALLOC),
    M("alloc-osqp-no-repair", OSQP, "            if not verified:", "            if False:",
      "OSQP answer accepted without the KKT check", T_ALLOC),
    M("alloc-osqp-snap", OSQP,
      "de = p.de_lo if de <= p.de_lo + tol_e else p.de_hi if de >= p.de_hi - tol_e else de",
      "de = p.de_lo if de <= p.de_lo - tol_e else p.de_hi if de >= p.de_hi + tol_e else de",
      "OSQP elevator not snapped to its bound", T_ALLOC),
    M("alloc-osqp-P01-sign", OSQP, "P01 = 2.0 * C.wm * p.c1 * p.c2", "P01 = -2.0 * C.wm * p.c1 * p.c2",
      "OSQP Hessian cross term sign (every answer then repaired)", T_ALLOC),
    M("alloc-osqp-fallback-rate", OSQP, "de = min(max(de_cf, p.de_lo), p.de_hi)", "de = de_cf",
      "fallback elevator not clipped into the rate box", T_ALLOC),
    # --- uncertainty process and scenario / closed-loop wiring
    M("unc-shared-stream", UNC, ".standard_normal((n, 2, NP)) for s in seeds], axis=2)",
      ".standard_normal((n, 2, 1)).repeat(NP, axis=2) for s in seeds], axis=2)", "one noise stream for all five multipliers", T_UNC),
    M("unc-seed-ignored", UNC, "np.random.default_rng(s).standard_normal", "np.random.default_rng(1).standard_normal",
      "seed ignored", T_UNC),
    M("unc-sigma-nsigma", UNC, "return (self.upper - self.lower) / (2.0 * self.n_sigma)",
      "return (self.upper - self.lower) / self.n_sigma", "sigma twice as large", T_UNC),
    M("unc-T-tau", UNC, "T = tau / 2.0", "T = tau", "lag time constant = tau", T_UNC),
    M("unc-no-stationary-start", UNC, 'e[0] = np.einsum("ij,jn->in", L0, w[0])', "e[0] = e[0]",
      "process not started from its stationary distribution", T_UNC),
    M("unc-drive-off-by-one", UNC, "drive[1:] += Ad[1, 0] * x1[:-1]", "drive[1:] += Ad[1, 0] * x1[1:]",
      "second lag driven by x1 one step late", T_UNC),
    M("unc-drive-index", UNC, "drive[1:] += Ad[1, 0] * x1[:-1]", "drive[1:] += Ad[0, 1] * x1[:-1]",
      "second lag driven through Ad[0, 1] (= 0): first lag disconnected", T_UNC),
    M("unc-lag-pole-index", UNC, "a = Ad[0, 0]", "a = Ad[1, 1]", "recursion pole from Ad[1, 1]", T_UNC),
    # Not equivalent (issue 21): on the Van Loan branch expm gives Ad[0, 0] and Ad[1, 1] 1 ulp apart in
    # about a fifth of (dt, tau) cases; the label was removed and the result counts as it comes.
    M("unc-no-clip", UNC,
      "values = np.clip(settings.mean + x2 * sigma, lower, upper)",
      "values = settings.mean + x2 * sigma", "multipliers not clipped to Table 1", T_UNC),
    M("unc-corners-reversed", UNC, "return np.array(list(itertools.product(*settings.bounds)))",
      "return np.array(list(itertools.product(*settings.bounds[::-1])))[:, ::-1]",
      "corners with the last multiplier slowest", T_UNC),
    M("scn-reversed-stack", EXO, "for j in range(n_p)]", "for j in reversed(range(n_p))]",
      "multipliers fed to the plant in reversed order", T_SIM),
    M("scn-corner-off-by-one", SCN, "corners(options.uncertainty)[options.uncertainty_corner]",
      "corners(options.uncertainty)[options.uncertainty_corner - 1]", "--corner K runs corner K - 1", T_SIM),
    M("scn-nominal-ignored", SCN, "    if options.nominal:\n        values = np.ones_like(values)",
      "    if False:\n        values = np.ones_like(values)", "nominal flag ignored", T_SIM),
    M("scn-time-off-by-one", EXO, "t = np.arange(start, stop) * self.dt",
      "t = np.arange(start + 1, stop + 1) * self.dt",
      "commands and multipliers one step early", T_SIM),
    M("scn-kappa-schedule-ignored", EXO, "return np.vstack([V_c, gamma_c, self.kappa(t), *p])",
      "return np.vstack([V_c, gamma_c, self.kappa(0 * t), *p])", "kappa schedule steps ignored", T_SIM),
    M("scn-substeps-ignored", SCN, "substeps=options.substeps, backend=options.backend",
      "substeps=1, backend=options.backend", "SimulationOptions.substeps ignored by the scenario", T_SIM),
    M("cl-p-reversed", CL, "p = w[3:]", "p = w[3:][::-1]",
      "closed loop passes the multipliers reversed", T_SIM),
    M("cl-substeps-ignored", CL,
      "plant = plant_step_function(controller.params, controller.aero, dt, substeps, parameters)",
      "plant = plant_step_function(controller.params, controller.aero, dt, 1, parameters)", "substeps ignored", T_SIM),
    M("cl-rk4-stage", PLANT, "k3 = model.dynamics(xk + h / 2 * k2, u, p)", "k3 = model.dynamics(xk + h / 2 * k1, u, p)",
      "RK4 third stage from k1", T_SIM),
    M("cl-out-qbar-thrust-swap", CL, "return [forces[n] for n in LOGGED_FORCES]",
      'return [forces[n] for n in ("thrust", "dynamic_pressure", "control_moment")]',
      "logged dynamic pressure and thrust swapped", T_SIM + ("tests/test_fmu.py",)),
    M("unc-corners-paper-count", SCN, "n_corners = 2 ** len(self.uncertainty.parameters)", "n_corners = 32",
      "corner range hard-coded to the paper's 32", ("tests/test_uncertain_registry.py",)),
    # --- export: C API templates, C library, FMU
    M("export-allocate-swap", API_C, "arg_[2] = &dynamic_pressure, arg_[3] = &thrust),",
      "arg_[2] = &thrust, arg_[3] = &dynamic_pressure),", "hsv_allocate with q_bar and T swapped", T_EXPORT),
    M("export-allocate-flags-swap", API_C, "res_[4] = out + 4,\n              res_[5] = out + 5));",
      "res_[4] = out + 5,\n              res_[5] = out + 4));", "hsv_allocate: saturation flags swapped", T_EXPORT),
    M("export-qp-prev-swap", API_C, "arg_[4] = &delta_e_prev, arg_[5] = &phi_prev",
      "arg_[4] = &phi_prev, arg_[5] = &delta_e_prev", "hsv_allocate_qp: previous deflections swapped", T_EXPORT),
    M("export-plant-step-fn", API_C, "HSV_CALL(hsv_plant_rk4,", "HSV_CALL(hsv_dynamics,",
      "hsv_plant_step returns the derivative, not the RK4 step", T_EXPORT),
    M("export-ctrl-cmd-swap", API_C, "arg_[2] = &V_c, arg_[3] = &gamma_c", "arg_[2] = &gamma_c, arg_[3] = &V_c",
      "hsv_controller_step: V_c and gamma_c swapped", T_EXPORT),
    M("export-init-args-swap", API_C, "arg_[3] = &V0, arg_[4] = &gamma0", "arg_[3] = &gamma0, arg_[4] = &V0",
      "hsv_controller_init: V0 and gamma0 swapped", T_EXPORT),
    M("export-ctrl-no-commit", API_C, "if (status == 0) memcpy(ctrl->c, c_next, sizeof c_next);",
      "if (status != 0) memcpy(ctrl->c, c_next, sizeof c_next);", "controller state never advanced", T_EXPORT),
    M("export-main-p", CLIB, '"p_nominal": ", ".join(["1.0"] * len(parameters))',
      '"p_nominal": ", ".join(["1.0"] * (len(parameters) - 1) + ["1.05"])', "example main.c not nominal", T_EXPORT),
    M("export-limits-swap", CLIB,
      '(("elevator_limit", params.elevator_limit), ("nozzle_limit", params.nozzle_limit),',
      '(("elevator_limit", params.nozzle_limit), ("nozzle_limit", params.elevator_limit),',
      "header and README state the elevator and nozzle limits swapped", T_EXPORT),
    M("export-render-check", CLIB, "    if wanted != set(values):", "    if False:",
      "template placeholders not checked against the values", T_EXPORT),
    M("fmu-plant-qbar-thrust-swap", FMU, 'y = ca.vertcat(s, s[2] + s[3], forces["dynamic_pressure"], forces["thrust"])',
      'y = ca.vertcat(s, s[2] + s[3], forces["thrust"], forces["dynamic_pressure"])', "plant FMU: dynamic_pressure and thrust outputs swapped",
      T_FMU),
    M("fmu-ctrl-cmd-swap", FMU, "ctrl.step(s, x, v[npar + 5], v[npar + 6], v[npar + 7])",
      "ctrl.step(s, x, v[npar + 6], v[npar + 5], v[npar + 7])", "controller FMU: V_cmd and gamma_cmd swapped", T_FMU),
    M("fmu-max-error-signed", FMU, "ca.fmax(s[nX], ca.fabs(V_err))", "ca.fmax(s[nX], V_err)",
      "closed-loop FMU: max |V error| takes the signed error", T_FMU),
    M("fmu-command-reversed", FMU, "p = [float(np.interp(time, t_u, p_u[:, j])) for j in range(p_u.shape[1])]",
      "p = [float(np.interp(time, t_u, p_u[:, j])) for j in reversed(range(p_u.shape[1]))]",
      "command file: multipliers in reversed order", T_FMU),
    M("fmu-period-check", FMU, "if abs(periods - round(periods)) > 1e-9 * max(1.0, periods) or round(periods) < 1:",
      "if False:", "export-fmu: duration not a whole number of periods accepted",
      ("tests/test_fmu.py::test_cli_bad_inputs_are_one_line_exit_2", "tests/test_fmu.py")),
    # --- CLI: flags reaching the library, range checks, exit codes
    M("cli-corner-ignored", STUDY_ARGS, "uncertainty_corner=args.corner)", "uncertainty_corner=None)",
      "hsv simulate --corner ignored", T_CLI),
    M("cli-duration-check", GUARDS, "if value is not None and not lo < value <= hi:", "if False:",
      "--duration range check removed", T_CLI),
    M("cli-seed-ignored", STUDY_ARGS, "uncertainty_corner=None, seed=args.seed)",
      "uncertainty_corner=None, seed=1)", "--seed ignored", T_CLI),
    M("cli-nominal-ignored", STUDY_ARGS, 'if getattr(args, "nominal", False):', "if False:", "hsv simulate --nominal ignored",
      T_CLI_SIM),
    M("cli-allocator-ignored", STUDY_ARGS, '("allocator", "controller", "allocator"),',
      '("allocator_", "controller", "allocator"),', "hsv simulate --allocator ignored", T_CLI_SIM),
    M("cli-norm-ignored", STUDY_ARGS, '("norm", "controller", "norm"),', '("norm_", "controller", "norm"),', "hsv simulate --norm ignored", T_CLI_SIM),
    M("cli-dt-ignored", STUDY_ARGS, '("dt", "controller", "dt"),', '("dt_", "controller", "dt"),',
      "hsv simulate --dt ignored", T_CLI_SIM),
    M("cli-controller-ignored", STUDY_ARGS, '("controller", "controller", "kind"),',
      '("controller_", "controller", "kind"),', "hsv simulate --controller ignored",
      T_CLI_SIM),
    M("cli-exit-code", BOUNDARY, "EXIT_OK, EXIT_CHECK_FAILED, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3",
      "EXIT_OK, EXIT_CHECK_FAILED, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 1, 3", "usage error exits 1", T_CLI),
    M("cli-interrupt-code", BOUNDARY, "EXIT_INTERRUPTED = 130", "EXIT_INTERRUPTED = 1", "Ctrl-C exits 1", T_CLI_MISC),
    M("cli-foreign-as-input", BOUNDARY, "EXPECTED = (HsvError,)",
      "EXPECTED = (HsvError, ValueError, KeyError, OSError, MemoryError)",
      "a ValueError / OSError from inside a command reported as bad input (exit 2)",
      ("tests/test_error_classes.py",) + T_CLI_MISC),
    M("cli-stderr", BOUNDARY, 'print(f"{command}: error: {first}{where}", file=sys.stderr)',
      'print(f"{command}: error: {first}{where}", file=sys.stdout)', "error printed on stdout", T_CLI),
    M("cli-set-name-check", PARAMS, "if name not in vehicle_names and name not in aero_names:", "if False:",
      "--set accepts unknown names", T_CLI),
    M("cli-gamma-radians", CLI, "trim(args.V, args.h, math.radians(args.gamma_deg), args.kappa, fix_elevator",
      "trim(args.V, args.h, args.gamma_deg, args.kappa, fix_elevator", "--gamma-deg passed as radians", T_CLI),
    M("cli-substeps-check", CLI,
      "if args.substeps is not None and not (SUBSTEPS_RANGE[0] <= args.substeps <= SUBSTEPS_RANGE[1]):",
      "if False:",
      "CLI --substeps range check removed", T_CLI),
    M("cli-run-size-override", GUARDS, "if steps > MAX_INTEGRATION_STEPS and not allow_long:",
      "if steps > MAX_INTEGRATION_STEPS:", "--allow-long silently ignored", T_CLI_MISC),
    M("cli-grid-min", GUARDS, "        if n < 2:", "        if n < 1:", "trim-map accepts one grid point per axis",
      T_CLI_MISC),
    M("cli-count-upper", GUARDS, "    if not lo <= value <= hi:", "    if not lo <= value:",
      "bench --repeats / --campaign-runs upper bound removed", T_CLI_MISC),
    M("cli-l1check-exit", CLI, 'return EXIT_OK if result["passed"] else EXIT_CHECK_FAILED', "return EXIT_OK",
      "l1-check exits 0 when (18) fails", T_CLI_MISC + ("tests/test_simulation.py::test_l1_check_cli",)),
    M("cli-simulate-json-exit", CLI,
      "print(json.dumps(result.to_json()))\n        return EXIT_CHECK_FAILED if diverged else EXIT_OK",
      "print(json.dumps(result.to_json()))\n        return EXIT_OK", "simulate --json exits 0 on a diverged run",
      T_CLI_MISC),
    M("cli-linearize-out-check", CLI, 'check_output_file(path, "--out", LINEARIZATION_SUFFIXES)', "pass",
      "linearize --out not checked before the work", T_CLI_MISC),
    M("cli-fmu-duration-check", CLI, "check_seed(args.seed)\n    check_duration_flag(args.duration)\n    study = study_from_args(args)\n    scenario, options",
      "check_seed(args.seed)\n    study = study_from_args(args)\n    scenario, options",
      "export-fmu --duration range check removed", T_CLI_MISC),
    M("cli-compare-limit-check", CLI, "if not 0 < args.elevator_limit_deg <= 20:", "if False:",
      "compare-allocation --elevator-limit-deg range check removed", T_CLI_MISC),
    M("cli-mc-threshold-check", MC, "if value is not None and not (math.isfinite(value) and value >= 0):",
      "if False:", "montecarlo --max-...-error threshold check removed", T_MC),
    M("cli-mc-set-ignored", MC, "backend=args.backend, vehicle=_parse_vehicle(args.set)",
      "backend=args.backend, vehicle=()", "montecarlo --set silently ignored", T_MC),
    M("cli-mc-exit", MC, "return 1 if campaign.n_failed else 0", "return 0",
      "montecarlo exits 0 when runs failed", T_MC),
)


def check_mutants(mutants) -> list[str]:
    """Problems with the mutant list: a missing file, a snippet not found exactly once, a no-op.

    A mutant whose snippet no longer matches the code would otherwise measure nothing; it is an
    error, reported before any mutant runs, never skipped.
    """
    problems, seen = [], set()
    for m in mutants:
        if m.id in seen:
            problems.append(f"{m.id}: duplicate id")
        seen.add(m.id)
        path = ROOT / m.file
        if not path.is_file():
            problems.append(f"{m.id}: file {m.file} not found")
            continue
        n = _source(m).count(m.old)
        if n != 1:
            problems.append(f"{m.id}: snippet found {n} times in {m.file} (must be exactly once): {m.old[:60]!r}")
        if m.old == m.new:
            problems.append(f"{m.id}: the mutation changes nothing")
        for t in m.tests:
            if not (ROOT / t.split("::")[0]).is_file():
                problems.append(f"{m.id}: test file {t} not found")
    return problems


def _report_path(arg) -> Path:
    return Path(arg) if arg else ROOT / "results" / "mutation" / "report.json"


LOCK = ROOT / ".mutate.lock"  # pid of the run in progress: one run at a time mutates the tree


def _active_run() -> int:
    """Pid of a mutation run still in progress in this tree, else 0."""
    try:
        pid = int(LOCK.read_text())
        os.kill(pid, 0)
        return pid
    except (OSError, ValueError):
        return 0


def _source(m) -> str:
    """The file as it is outside a mutation: its backup while a run has it mutated."""
    backup = ROOT / (m.file + ".mutate-orig")
    return (backup if backup.exists() else ROOT / m.file).read_text()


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
        _drop_pyc(m.file)
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *(tests or m.tests)]
        try:
            r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
            status = "survived" if r.returncode == 0 else "killed"
            # pytest's summary lines name a test file; a solver's own "ERROR in ..." output does not count.
            lines = [ln for ln in r.stdout.splitlines() if re.match(r"(FAILED|ERROR) \S+\.py", ln)]
            detail = lines[0] if lines else (r.stdout.strip().splitlines() or [""])[-1]
            if lines and all(ln.startswith("ERROR") for ln in lines):  # only collection/setup errors: keep why
                status = "error"
                detail += " | " + " / ".join((r.stdout + r.stderr).strip().splitlines()[-6:])
        except subprocess.TimeoutExpired:
            status, detail = "killed", f"timeout after {timeout:g} s"
    finally:
        path.write_text(original)
        backup.unlink(missing_ok=True)
        _drop_pyc(m.file)
    return {"status": status, "detail": detail[:300], "seconds": round(time.perf_counter() - t0, 1)}


# --- coverage map: source line -> the tests that execute it (for the drawn mutants)

MAP_DIR = ROOT / "results" / "mutation"
COV_DATA = MAP_DIR / "coverage.sqlite"
LINE_MAP = MAP_DIR / "line_tests.json"
_COV_RC = """[run]
source = hsv_casadi, allocation, trim, sims
data_file = {data}
parallel = true
patch = subprocess
"""


def build_coverage_map(pytest_args, name="") -> int:
    """Run pytest once under coverage with per-test contexts and write ``results/mutation/line_tests.json``.

    Needs ``coverage`` and ``pytest-cov`` (the ``test`` extra).  Python subprocesses a test starts
    are measured too (coverage's ``patch = subprocess``) and credited to that test by the plugin
    ``tools/mutate_covctx.py``.  The map holds {file: {line: [test node ids]}} and each test's
    measured time (under coverage: slower than a plain run, so timeouts built on it are generous).
    """
    import shutil
    MAP_DIR.mkdir(parents=True, exist_ok=True)
    for f in MAP_DIR.glob("coverage.sqlite*"):
        shutil.rmtree(f) if f.is_dir() else f.unlink()
    rc = MAP_DIR / "coverage.rc"
    rc.write_text(_COV_RC.format(data=COV_DATA))
    durations = MAP_DIR / "durations.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "tools"), os.environ.get("PYTHONPATH", "")]),
               HSV_MUTATE_COVDATA=str(COV_DATA), HSV_MUTATE_DURATIONS=str(durations))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "mutate_covctx", "--cov",
           f"--cov-config={rc}", "--cov-context=test", "--cov-report=", *pytest_args]
    print("mutate: " + " ".join(cmd), file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env)
    line_tests = _read_coverage(COV_DATA)
    out = LINE_MAP.with_name(f"line_tests-{name}.json") if name else LINE_MAP
    out.write_text(json.dumps({"pytest_args": list(pytest_args), "returncode": r.returncode,
                                    "seconds": round(time.perf_counter() - t0, 1),
                                    "durations": json.loads(durations.read_text()) if durations.exists() else {},
                                    "lines": line_tests}, indent=0, sort_keys=True))
    n = sum(len(v) for v in line_tests.values())
    print(f"mutate: {n} covered lines in {len(line_tests)} files -> {out.relative_to(ROOT)}", file=sys.stderr)
    return 0


def _numbits(blob: bytes):
    for i, byte in enumerate(blob):
        for b in range(8):
            if byte & (1 << b):
                yield i * 8 + b


def _read_coverage(data: Path) -> dict:
    """{relative file: {line: sorted node ids}} from coverage's SQLite data (stdlib sqlite3)."""
    import sqlite3
    out: dict = {}

    def read(db: Path, fixed_test=None):
        con = sqlite3.connect(db)
        try:
            files = dict(con.execute("select id, path from file"))
            ctx = dict(con.execute("select id, context from context"))
            for file_id, ctx_id, bits in con.execute("select file_id, context_id, numbits from line_bits"):
                test = fixed_test or ctx[ctx_id].rsplit("|", 1)[0]
                if not test:
                    continue
                try:
                    rel = Path(files[file_id]).resolve().relative_to(ROOT).as_posix()
                except ValueError:
                    continue
                lines = out.setdefault(rel, {})
                for ln in _numbits(bits):
                    lines.setdefault(str(ln), set()).add(test)
        finally:
            con.close()

    if data.exists():
        read(data)
    sub = Path(str(data) + ".sub")
    index = json.loads((sub / "index.json").read_text()) if (sub / "index.json").exists() else {}
    for f in sorted(sub.glob("*.*")) if sub.is_dir() else []:
        if f.name != "index.json" and f.name.split(".")[0] in index:
            try:
                read(f, index[f.name.split(".")[0]])
            except Exception as exc:  # a subprocess killed mid-write: its lines are lost, say so
                print(f"mutate: warning: {f.name}: {exc}", file=sys.stderr)
    return {f: {ln: sorted(t) for ln, t in lines.items()} for f, lines in out.items()}


# --- drawn mutants (tools/mutate_gen.py): a seeded, stratified sample of the systematic candidates

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mutate_gen  # noqa: E402  (standard library only, beside this file)

EQUIVALENT_FILE = ROOT / "tools" / "mutants_equivalent.json"
# C templates: coverage cannot see C, so a template mutant runs the tests that execute the Python
# module that reads the template (the lines named here read it or key its compiled build).
C_READERS = {
    "hsv_casadi/export/templates/": ("hsv_casadi/export/c_library.py", ("joinpath(name).read_text()", "def render(")),
    "hsv_casadi/export/fmu_templates/": ("hsv_casadi/export/fmu.py", ("(TEMPLATES / WRAPPER_SOURCE).read_text()",)),
    "sims/templates/flight_driver.c": ("sims/driver.py", ("for f in (PRELUDE, TEMPLATE)", "TEMPLATE.read_text()")),
    "sims/templates/flight_prelude.c": ("sims/driver.py", ("for f in (PRELUDE, TEMPLATE)", "PRELUDE.read_text()")),
    "sims/templates/first_order_recursion.c": ("sims/uncertainty.py", ("source = _RECURSION_C.read_text()",)),
}


def _gen_source(rel: str) -> str:
    backup = ROOT / (rel + ".mutate-orig")
    return (backup if backup.exists() else ROOT / rel).read_text()


def load_equivalent() -> dict:
    """{id: {file, line, old, new, proof}}; a label whose mutant no longer matches the tree is an error."""
    return json.loads(EQUIVALENT_FILE.read_text()) if EQUIVALENT_FILE.exists() else {}


def _load_map() -> dict:
    """The line -> tests map: line_tests.json merged with every line_tests-NAME.json (--map-name)."""
    files = sorted(MAP_DIR.glob("line_tests*.json"))
    if not files:
        raise SystemExit("mutate: error: no coverage map; run: python tools/mutate.py --coverage-map")
    merged = {"lines": {}, "durations": {}}
    for f in files:
        m = json.loads(f.read_text())
        merged["durations"].update(m["durations"])
        for file, lines in m["lines"].items():
            into = merged["lines"].setdefault(file, {})
            for ln, tests in lines.items():
                into[ln] = sorted(set(into.get(ln, ())) | set(tests))
    return merged


def _map_stamp() -> tuple:
    return tuple((f.name, f.stat().st_mtime_ns) for f in sorted(MAP_DIR.glob("line_tests*.json")))


@lru_cache(maxsize=None)
def _files_naming(rel: str) -> tuple:
    """Test files whose text names the module ``rel`` (its last dotted component as a word)."""
    name = Path(rel).stem
    if name == "__init__":
        name = Path(rel).parent.name
    word = re.compile(rf"\b{re.escape(name)}\b")
    return tuple(sorted(str(p.relative_to(ROOT)) for p in (ROOT / "tests").glob("test_*.py")
                        if word.search(p.read_text(errors="replace"))))


def tests_for(c, cmap) -> list:
    """Node ids of the tests that execute the candidate's lines, fastest first (a C template: its readers')."""
    lines = cmap["lines"]
    tests, named = set(), set()
    if c.file.endswith(".py"):
        for ln in range(c.line, c.last_line + 1):
            tests.update(lines.get(c.file, {}).get(str(ln), ()))
        if not tests and c.toplevel:
            # Import-time code (module / class level) runs during collection, outside any test's
            # context: every test that executes some line of the module depends on it, and so may
            # every test file that names the module without calling into it (a test that inspects a
            # class's dataclass parameters executes none of the module's lines).
            for ts in lines.get(c.file, {}).values():
                tests.update(ts)
            named = set(_files_naming(c.file))
    else:
        # every test that executes the Python module reading the template (a compiled build is
        # cached across tests and processes, so the reading line itself runs for only a few of them)
        for prefix, (py, _patterns) in C_READERS.items():
            if c.file.startswith(prefix):
                for ts in lines.get(py, {}).values():
                    tests.update(ts)
    d = cmap["durations"]
    # A module- or class-scoped fixture runs inside the first test that asks for it, so its lines are
    # credited to that test alone; the file's other tests check what it built (an exported library, a
    # campaign).  Run every test of each file a selected test is in.
    files = {t.split("::")[0] for t in tests} | named
    tests.update(t for t in d if t.split("::")[0] in files)
    return sorted(tests, key=lambda t: (d.get(t, 0.0), t))


def _drop_pyc(rel: str) -> None:
    """Remove the module's cached bytecode: a same-size edit within one second would reuse it."""
    p = ROOT / rel
    if p.suffix == ".py":
        for f in (p.parent / "__pycache__").glob(p.stem + ".*.pyc"):
            f.unlink(missing_ok=True)


def run_candidate(c, cmap, extra=(), timeout_factor: float = 3.0) -> dict:
    tests = list(extra) + [t for t in tests_for(c, cmap) if t.split("::")[0] not in extra]
    if not tests:
        return {"status": "survived", "detail": "no test executes this line", "seconds": 0.0, "tests": 0}
    base = sum(cmap["durations"].get(t, 1.0) for t in tests)  # a file given whole (--add-tests): 1 s
    # timeout_factor x the tests' own measured time (at least 60 s), plus 30 s for the interpreter start
    # and the collection, which the per-test times of the map do not contain.  A mutant that changes the
    # generated C recompiles it (not in the map's warm times), and a shared machine runs slower than the
    # map's: a timeout counts as killed but is reported apart ("timeout" in its detail) for a rerun.
    timeout = max(60.0, timeout_factor * base) + 30.0
    path = ROOT / c.file
    original = path.read_text()
    try:
        mutated = c.apply(original)
    except ValueError as exc:
        return {"status": "invalid", "detail": str(exc)}
    backup = ROOT / (c.file + ".mutate-orig")
    backup.write_text(original)
    t0 = time.perf_counter()
    try:
        path.write_text(mutated)
        _drop_pyc(c.file)
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
        try:
            r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
            status = "survived" if r.returncode == 0 else "killed"
            lines = [ln for ln in r.stdout.splitlines() if re.match(r"(FAILED|ERROR) \S+\.py", ln)]
            detail = lines[0] if lines else (r.stdout.strip().splitlines() or [""])[-1]
            if r.returncode == 5:  # no tests collected: a map naming tests that no longer exist
                status = "error"
        except subprocess.TimeoutExpired:
            status, detail = "killed", f"timeout after {timeout:g} s"
    finally:
        path.write_text(original)
        backup.unlink(missing_ok=True)
        _drop_pyc(c.file)
    return {"status": status, "detail": detail[:300], "seconds": round(time.perf_counter() - t0, 1),
            "tests": len(tests), "timeout": round(timeout)}


def _interleave(picked: list) -> list:
    """Run order: packages interleaved in proportion (a run stopped early is still a stratified sample)."""
    by_pkg: dict = {}
    for c in picked:
        by_pkg.setdefault(mutate_gen.package_of(c.file), []).append(c)
    keyed = [((i + 0.5) / len(cs), p, c) for p, cs in by_pkg.items() for i, c in enumerate(cs)]
    return [c for _, _, c in sorted(keyed, key=lambda t: (t[0], t[1]))]


def drawn_summary(picked: list, results: dict, equivalent: dict, all_cands: list) -> list:
    """Rows per package: candidates, sampled, run, killed, survivors (non-equivalent / uncovered), equivalent, score."""
    rows = {}
    for c in all_cands:
        rows.setdefault(mutate_gen.package_of(c.file), dict(candidates=0, sampled=0, run=0, killed=0,
                                                             survived=0, uncovered=0, equivalent=0))
        rows[mutate_gen.package_of(c.file)]["candidates"] += 1
    for c in picked:
        row = rows[mutate_gen.package_of(c.file)]
        row["sampled"] += 1
        r = results.get(c.id)
        if not r or r["status"] not in ("killed", "survived"):
            continue
        row["run"] += 1
        if r["status"] == "killed":
            row["killed"] += 1
        elif c.id in equivalent:
            row["equivalent"] += 1
        else:
            row["survived"] += 1
            row["uncovered"] += r.get("tests", 1) == 0
    total = {k: sum(r[k] for r in rows.values()) for k in next(iter(rows.values()))}
    out = []
    for name, r in sorted(rows.items()) + [("all", total)]:
        den = r["killed"] + r["survived"]
        out.append((name, r, r["killed"] / den if den else None))
    return out


def drawn_markdown(rows) -> str:
    lines = ["| package | candidates | sampled | run | killed | survived (non-equiv.) | of which no test runs the line "
             "| equivalent | score |", "|---|---|---|---|---|---|---|---|---|"]
    for name, r, score in rows:
        sc = "n/a" if score is None else f"{100 * score:.1f} %"
        lines.append(f"| {name} | {r['candidates']} | {r['sampled']} | {r['run']} | {r['killed']} | {r['survived']} "
                     f"| {r['uncovered']} | {r['equivalent']} | {sc} |")
    return "\n".join(lines)


def main_drawn(args, ids) -> int:
    cands = mutate_gen.candidates(ROOT, read=_gen_source)
    by_id = {c.id: c for c in cands}
    if args.list_candidates:
        counts: dict = {}
        for c in cands:
            counts.setdefault(mutate_gen.package_of(c.file), {}).setdefault(c.op, 0)
            counts[mutate_gen.package_of(c.file)][c.op] += 1
        ops = sorted({c.op for c in cands})
        print("package".ljust(24) + "".join(o.rjust(9) for o in ops) + "    total")
        for pkg in sorted(counts):
            print(pkg.ljust(24) + "".join(str(counts[pkg].get(o, 0)).rjust(9) for o in ops)
                  + str(sum(counts[pkg].values())).rjust(9))
        print("all".ljust(24) + "".join(str(sum(c.op == o for c in cands)).rjust(9) for o in ops) + str(len(cands)).rjust(9))
        return 0
    equivalent = load_equivalent()
    stale = [i for i, e in equivalent.items() if i not in by_id or (by_id[i].old, by_id[i].new) != (e["old"], e["new"])]
    if stale:
        print(f"mutate: error: equivalence label(s) that match no candidate: {', '.join(stale)}", file=sys.stderr)
        return 2
    picked = _interleave(mutate_gen.sample(cands, args.sample, args.seed)) if args.sample else []
    if ids:
        unknown = sorted(set(ids) - set(by_id))
        if unknown:
            print(f"mutate: error: unknown candidate id(s) {', '.join(unknown)}", file=sys.stderr)
            return 2
        selected = [by_id[i] for i in dict.fromkeys(ids)]
        picked = picked or selected
    else:
        selected = picked
    report = Path(args.report) if args.report else MAP_DIR / f"drawn-seed{args.seed}.json"
    results = json.loads(report.read_text()) if report.exists() else {}
    if args.rerun:
        results = {} if not ids else {k: v for k, v in results.items() if k not in ids}
    if args.list:
        for c in selected:
            r = results.get(c.id, {})
            print(f"{c.id:<52} {c.file}:{c.line}:{c.col} {c.describe()} [{r.get('status', 'not run')}]"
                  + (" [equivalent]" if c.id in equivalent else ""))
        return 0
    if args.markdown:
        print(drawn_markdown(drawn_summary(picked, results, equivalent, cands)))
        return 0
    cmap, stamp = _load_map(), _map_stamp()
    other = _active_run()
    if other:
        print(f"mutate: error: another mutation run (pid {other}) is mutating this tree; wait for it", file=sys.stderr)
        return 2
    LOCK.write_text(str(os.getpid()))
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        for rel in {c.file for c in cands}:
            backup = ROOT / (rel + ".mutate-orig")
            if backup.exists():
                os.replace(backup, ROOT / rel)
                print(f"restored {rel} from an interrupted run", file=sys.stderr)
        report.parent.mkdir(parents=True, exist_ok=True)
        todo = [c for c in selected if c.id not in results]
        t_start = time.perf_counter()
        for n, c in enumerate(todo, 1):
            if args.max_minutes and time.perf_counter() - t_start > 60 * args.max_minutes:
                print(f"mutate: stopped after {args.max_minutes:g} min ({n - 1} of {len(todo)} run)", file=sys.stderr)
                break
            if LINE_MAP.parent.exists() and _map_stamp() != stamp:  # a map pass finished meanwhile
                cmap, stamp = _load_map(), _map_stamp()
            r = run_candidate(c, cmap, tuple(args.add_tests or ()), args.timeout_factor)
            r.update(file=c.file, line=c.line, col=c.col, old=c.old, new=c.new, op=c.op)
            results[c.id] = r
            tmp = report.with_suffix(".tmp")
            tmp.write_text(json.dumps(results, indent=1))
            os.replace(tmp, report)
            print(f"[{n}/{len(todo)}] {c.id}: {r['status']} ({r.get('seconds', 0)} s, {r.get('tests', 0)} tests) "
                  f"{c.describe()} | {r['detail'][:120]}", flush=True)
    finally:
        LOCK.unlink(missing_ok=True)
    print(drawn_markdown(drawn_summary(picked, results, equivalent, cands)))
    return 0


def summary(results: dict) -> dict:
    by_id = {m.id: m for m in MUTANTS}
    done = [(by_id[i], r) for i, r in results.items() if i in by_id and r["status"] in ("killed", "survived")]
    killed = sum(r["status"] == "killed" for _, r in done)
    survived = [m.id for m, r in done if r["status"] == "survived" and not m.equivalent]
    equivalent = [m.id for m, r in done if r["status"] == "survived" and m.equivalent]
    denominator = killed + len(survived)
    unscored = {i: r["status"] for i, r in results.items() if i in by_id and r["status"] not in ("killed", "survived")}
    return {"run": len(done), "killed": killed, "survived_non_equivalent": survived,
            "survived_equivalent": equivalent, "not_scored": unscored,
            "not_run": [m.id for m in MUTANTS if m.id not in results],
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
    rows.append(f"{s['run']} of {len(MUTANTS)} mutants run, {s['killed']} killed, "
                f"{len(s['survived_equivalent'])} equivalent survivors, "
                f"{len(s['survived_non_equivalent'])} non-equivalent survivors; score {score}"
                + (f"; not scored (error/invalid): {', '.join(sorted(s['not_scored']))}" if s["not_scored"] else ""))
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", action="append", default=[], metavar="ID[,ID...]", help="run only these mutants")
    ap.add_argument("--rerun", action="store_true", help="run again even if in the report (all, or the --only ones)")
    ap.add_argument("--timeout", type=float, default=400.0, help="seconds per pytest run (default 400)")
    ap.add_argument("--tests", nargs="+", help="pytest arguments replacing every mutant's own subset")
    ap.add_argument("--report", help="JSON report (default results/mutation/report.json)")
    ap.add_argument("--markdown", action="store_true", help="print the report as a Markdown table and exit")
    ap.add_argument("--coverage-map", nargs="?", const="", metavar="'PYTEST ARGS'",
                    help="run pytest (these arguments, one shell-quoted string; default the whole suite) once "
                         "under coverage and write "
                         "the line -> tests map the drawn mutants use (results/mutation/line_tests.json)")
    ap.add_argument("--map-name", default="", help="--coverage-map: write line_tests-NAME.json (merged with the "
                    "others when mutants run), e.g. the slow tests mapped in a second pass")
    ap.add_argument("--sample", type=int, default=0, metavar="N",
                    help="drawn mutants: a seeded sample of N stratified by package (tools/mutate_gen.py)")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    ap.add_argument("--list-candidates", action="store_true", help="drawn mutants: counts per package and operator")
    ap.add_argument("--add-tests", nargs="+", metavar="TEST_FILE",
                    help="drawn mutants: run these test files first, besides the map's tests (tests written "
                         "after the map was built, e.g. to rerun the survivors)")
    ap.add_argument("--timeout-factor", type=float, default=3.0,
                    help="drawn mutants: timeout = max(60, factor x the tests' mapped time) + 30 s (default 3)")
    ap.add_argument("--max-minutes", type=float, default=0.0, help="drawn mutants: stop starting new ones after this")
    args = ap.parse_args(argv)
    if args.coverage_map is not None:
        import shlex
        return build_coverage_map(shlex.split(args.coverage_map), args.map_name)

    if not (args.timeout_factor >= 1):
        print(f"mutate: error: --timeout-factor must be >= 1, got {args.timeout_factor:g}", file=sys.stderr)
        return 2
    ids = [i for group in args.only for i in group.split(",") if i]
    if args.sample or args.list_candidates or (ids and all(i.startswith("gen-") for i in ids)):
        return main_drawn(args, ids)
    unknown = sorted(set(ids) - {m.id for m in MUTANTS})
    if unknown:
        print(f"mutate: error: unknown mutant id(s) {', '.join(unknown)}; see --list", file=sys.stderr)
        return 2
    if not (args.timeout > 0):
        print(f"mutate: error: --timeout must be > 0 s, got {args.timeout:g}", file=sys.stderr)
        return 2
    by_id = {m.id: m for m in MUTANTS}
    selected = [by_id[i] for i in dict.fromkeys(ids)] if ids else list(MUTANTS)  # --only: in the order given
    problems = check_mutants(MUTANTS)  # the whole list: a stale snippet is an error, never a skip
    if problems:
        print(f"mutate: error: {len(problems)} mutant(s) do not match the code; update MUTANTS:", file=sys.stderr)
        for line in problems:
            print(f"  {line}", file=sys.stderr)
        return 2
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
    other = _active_run()
    if other:
        print(f"mutate: error: another mutation run (pid {other}) is mutating this tree; wait for it", file=sys.stderr)
        return 2
    LOCK.write_text(str(os.getpid()))
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # kill PID: the finally blocks restore the file
    try:
        return _run(selected, results, report, args)
    finally:
        LOCK.unlink(missing_ok=True)


def _run(selected, results, report, args) -> int:
    _restore_leftovers()  # only here, under the lock: a leftover is never another run's live mutant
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
    print(json.dumps({k: v for k, v in s.items() if k != "not_run"} | {"not_run": len(s["not_run"])}, indent=1))
    return 1 if any(v == "invalid" for v in s["not_scored"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
