"""The closed-loop chunk with its bookkeeping inside the generated code.

One chunk is ``n_intervals`` log intervals of ``log_every`` controller periods each.  Every step
carries, next to the plant and controller state, the running statistics of the flight (maxima
with their times, sums of squares, control extrema, saturation counters) and a divergence
monitor; the chunk outputs only the first sample of each log interval.  Python therefore touches
a chunk once: it reads the accumulated vector and the decimated samples.

Layout of the accumulated vector ``Z``: ``[X (plant; controller) | STAT_NAMES]``; ``zero`` holds 0.0
and makes the NaN/inf test of a whole vector one sum: ``zero * sum(v) == 0`` fails when some entry is
NaN or +-inf, or when the sum of finite entries overflows (an entry beyond ~1e306: an exploding run);
a literal 0 would be simplified away.  A step *counts* when the run is still alive, the step lies before ``n_end`` (the last
chunk is padded) and its result is good; the statistics follow the rules the Python loop used
(strictly greater maxima keep the first step reaching the peak, times are ``k * dt``).
"""
from __future__ import annotations

import casadi as ca

from hsv_casadi.control.controller import AUX_NAMES, Controller
from hsv_casadi.control.closed_loop_function import LOGGED_FORCES, exogenous_names, logged_forces
from hsv_casadi.core.model import NX, STATE_NAMES, vehicle_model
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.uncertain import PAPER_PARAMETERS

#: Names of the per-step outputs of the closed-loop step, in order.
OUTPUT_NAMES: tuple[str, ...] = ("beta_c", "delta_e", "phi") + AUX_NAMES + LOGGED_FORCES
#: Outputs the bookkeeping needs at every step (the others are computed only on logged steps).
LEAN_OUTPUTS = 3 + len(AUX_NAMES)
#: Physical envelope beyond which a run is declared diverged (the model and its fits mean nothing there).
DIVERGENCE_LIMITS = {"V": (500.0, 12000.0), "h": (0.0, 100000.0), "alpha": (-0.6, 0.6), "q": (-2.0, 2.0)}
CONTROL_NAMES = ("beta_c", "delta_e", "phi")
SATURATION_NAMES = ("sat_throttle", "sat_elevator", "sat_nozzle")
#: Running quantities carried in ``Z`` after the state, in order.
STAT_NAMES: tuple[str, ...] = (
    "alive", "k", "n_end", "n", "max_V_err", "t_max_V_err", "max_gamma_err", "t_max_gamma_err",
    "sum_V_err2", "sum_gamma_err2", "max_moment_err", "sum_moment_err2", "max_moment_demand",
    *(f"min_{n}" for n in CONTROL_NAMES), *(f"max_{n}" for n in CONTROL_NAMES), *SATURATION_NAMES,
    "bad_step", "zero")
#: Common-subexpression elimination when building a step: the controller and the plant each form the
#: same dynamic pressure, density and sines; merging them removes 8 of 18 sin and 1 of 5 exp calls per
#: step and leaves every value bit-identical (the same operations on the same operands).
_CSE = {"cse": True}


def _all_finite(values, zero: ca.SX) -> ca.SX:
    total = 0
    for v in values:
        total = total + v
    return zero * total == 0  # false if any value is NaN or +-inf (0 * inf = NaN), or the sum overflows


def _all(flags) -> ca.SX:
    out = flags[0]
    for f in flags[1:]:
        out = ca.logic_and(out, f)
    return out


def bookkeeping_step(controller: Controller, n_w: int, substeps: int, full: bool,
                     parameters: tuple = PAPER_PARAMETERS) -> ca.Function:
    """``(Z, w) -> Z_next`` (``full``: ``-> (Z_next, sample)``, sample = [plant state at the step's start; outputs]).

    Parameters
    ----------
    controller : Controller
        Supplies the step, the vehicle and ``dt``.
    n_w : int
        Exogenous inputs per step ([V_c, gamma_c, kappa_c, p]).
    substeps : int
        RK4 steps per controller period.
    full : bool
        Also compute the outputs only the log needs (dynamic pressure, thrust, control moment).
    parameters : tuple of str
        The plant's uncertain parameters (``p``, default: the paper's five); ``n_w`` is 3 + their number.
    """
    if n_w != len(exogenous_names(parameters)):
        raise ValueError(f"n_w = {n_w} exogenous inputs, expected {len(exogenous_names(parameters))}: "
                         f"{', '.join(exogenous_names(parameters))}")
    dt = controller.settings.dt
    nX = NX + controller.n_state
    ns = len(STAT_NAMES)
    Z = ca.SX.sym("Z", nX + ns)
    w = ca.SX.sym("w", n_w)
    X, S = Z[:nX], Z[nX:]
    s = {n: S[i] for i, n in enumerate(STAT_NAMES)}
    x, c, p = X[:NX], X[NX:], w[3:]
    c_next, u, aux = controller.step(c, x, w[0], w[1], w[2])
    x_next = plant_step_function(controller.params, controller.aero, dt, substeps, parameters)(x, u, p)
    out = ca.vertcat(u, aux)
    o = {n: out[i] for i, n in enumerate(OUTPUT_NAMES[:LEAN_OUTPUTS])}
    # Inside the envelope (comparisons are false for NaN), and every other value finite.
    checks = [ca.logic_and(x_next[i] >= DIVERGENCE_LIMITS[n][0], x_next[i] <= DIVERGENCE_LIMITS[n][1])
              for i, n in enumerate(STATE_NAMES) if n in DIVERGENCE_LIMITS]
    others = [x_next[i] for i, n in enumerate(STATE_NAMES) if n not in DIVERGENCE_LIMITS]
    others += [c_next[i] for i in range(c_next.numel())] + [out[i] for i in range(out.numel())]
    good = _all(checks + [_all_finite(others, s["zero"])])
    in_range = s["k"] < s["n_end"]
    counts = _all([s["alive"], in_range, good])
    fails = _all([s["alive"], in_range, ca.logic_not(good)])

    def add(total, term):
        return total + ca.if_else(counts, term, 0.0)

    def peak(prev, prev_t, value):
        new = ca.logic_and(counts, value > prev)  # strictly greater: the first step reaching the peak
        return ca.if_else(new, value, prev), ca.if_else(new, s["k"] * dt, prev_t)

    V_err, gamma_err = x[0] - o["V_r"], x[3] - o["gamma_r"]
    demanded = controller.params.pitch_inertia * o["delta_M_c"]
    moment_err = o["allocated_moment"] - demanded
    nxt = dict(s)
    nxt["alive"] = ca.logic_and(s["alive"], ca.logic_not(fails))
    nxt["k"] = s["k"] + 1
    nxt["n"] = add(s["n"], 1.0)
    nxt["max_V_err"], nxt["t_max_V_err"] = peak(s["max_V_err"], s["t_max_V_err"], ca.fabs(V_err))
    nxt["max_gamma_err"], nxt["t_max_gamma_err"] = peak(s["max_gamma_err"], s["t_max_gamma_err"], ca.fabs(gamma_err))
    nxt["sum_V_err2"] = add(s["sum_V_err2"], V_err * V_err)
    nxt["sum_gamma_err2"] = add(s["sum_gamma_err2"], gamma_err * gamma_err)
    nxt["max_moment_err"] = ca.if_else(counts, ca.fmax(s["max_moment_err"], ca.fabs(moment_err)), s["max_moment_err"])
    nxt["sum_moment_err2"] = add(s["sum_moment_err2"], moment_err * moment_err)
    nxt["max_moment_demand"] = ca.if_else(counts, ca.fmax(s["max_moment_demand"], ca.fabs(demanded)),
                                          s["max_moment_demand"])
    for n in CONTROL_NAMES:
        nxt[f"min_{n}"] = ca.if_else(counts, ca.fmin(s[f"min_{n}"], o[n]), s[f"min_{n}"])
        nxt[f"max_{n}"] = ca.if_else(counts, ca.fmax(s[f"max_{n}"], o[n]), s[f"max_{n}"])
    for n in SATURATION_NAMES:
        nxt[n] = add(s[n], o[n])
    nxt["bad_step"] = ca.if_else(fails, s["k"], s["bad_step"])
    Z_next = ca.vertcat(x_next, c_next, *[nxt[n] for n in STAT_NAMES])
    if not full:
        return ca.Function("hsv_closed_loop_lean_step", [Z, w], [Z_next], ["Z", "w"], ["Z_next"], _CSE)
    model = vehicle_model(controller.params, controller.aero, parameters)
    sample = ca.vertcat(x, out, *logged_forces(model, x, u, p))
    return ca.Function("hsv_closed_loop_logged_step", [Z, w], [Z_next, sample], ["Z", "w"], ["Z_next", "sample"],
                       _CSE)


def interval_chunk(controller: Controller, n_w: int, n_intervals: int, log_every: int, substeps: int,
                   parameters: tuple = PAPER_PARAMETERS) -> ca.Function:
    """``(Z0, W[n_w x n_intervals log_every]) -> (Z after each interval, sample of each interval)`` (VM Function).

    Each interval is one logged step (all outputs) and ``log_every - 1`` lean steps (a ``fold``);
    the intervals are rolled by ``mapaccum``.
    """
    logged = bookkeeping_step(controller, n_w, substeps, full=True, parameters=parameters)
    Z = ca.MX.sym("Z", logged.size1_in(0))
    W = ca.MX.sym("W", n_w, log_every)
    Z1, sample = logged(Z, W[:, 0])
    if log_every > 1:
        Z1 = bookkeeping_step(controller, n_w, substeps, full=False, parameters=parameters).fold(log_every - 1)(Z1, W[:, 1:])
    interval = ca.Function("hsv_log_interval", [Z, W], [Z1, sample], ["Z", "W"], ["Z_next", "sample"])
    rolled = interval.mapaccum("hsv_closed_loop_chunk", n_intervals)
    # CasADi names a long mapaccum after its nesting (e.g. ..._acc10_acc10): give the chunk one fixed name.
    Z0, Wc = ca.MX.sym("Z0", Z.shape[0]), ca.MX.sym("W", n_w, n_intervals * log_every)
    return ca.Function("hsv_closed_loop_chunk", [Z0, Wc], rolled(Z0, Wc), ["Z0", "W"], ["Z", "samples"])
