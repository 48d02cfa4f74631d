"""Sampled-data closed loop: the L1 controller step driving the continuous plant, rolled in chunks.

One closed-loop step of period ``dt``: the controller samples the plant state, produces
[beta_c, delta_e, phi], which is held (zero-order hold) while the plant equations (1), (4)
are integrated over ``dt`` by ``substeps`` classical Runge-Kutta steps with the Table 1
multipliers of that step.  ``Function.mapaccum`` rolls ``chunk`` such steps inside one CasADi
call; Python only loops over chunks (to check for NaN/divergence, record a decimated history
and report progress).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Optional

import casadi as ca
import numpy as np

from hsv_casadi.control.controller import AUX_NAMES, Controller
from hsv_casadi.core.codegen import compiled
from hsv_casadi.core.errors import HsvError
from hsv_casadi.core.model import NP, NX, STATE_NAMES, vehicle_model

#: Names of the per-step outputs of the closed-loop step, in order.
OUTPUT_NAMES: tuple[str, ...] = ("beta_c", "delta_e", "phi") + AUX_NAMES + (
    "dynamic_pressure", "thrust", "control_moment")
#: Exogenous inputs per step.
EXOGENOUS_NAMES: tuple[str, ...] = ("V_c", "gamma_c", "kappa_c") + tuple(f"p{i}" for i in range(NP))


class SimulationDiverged(HsvError, RuntimeError):
    """The plant state became NaN/inf or left its physical range; the message says when and where.

    ``time_s`` holds the simulated time of the first bad step, s (None if unknown).
    """

    def __init__(self, message: str, time_s: Optional[float] = None):
        super().__init__(message)
        self.time_s = time_s


@lru_cache(maxsize=16)
def plant_step_function(params, aero, dt: float, substeps: int = 1) -> ca.Function:
    """``(x, u, p) -> x_next``: RK4 over ``dt`` (``substeps`` steps) with ``u`` and ``p`` held."""
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    model = vehicle_model(params, aero)
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", 3), ca.SX.sym("p", NP)
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = model.dynamics(xk, u, p)
        k2 = model.dynamics(xk + h / 2 * k1, u, p)
        k3 = model.dynamics(xk + h / 2 * k2, u, p)
        k4 = model.dynamics(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("hsv_plant_rk4", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])


@lru_cache(maxsize=16)
def closed_loop_function(controller: Controller, substeps: int = 1) -> ca.Function:
    """``(X = [x; c], w = [V_c, gamma_c, kappa_c, p]) -> (X_next, out)`` for one controller period."""
    dt = controller.settings.dt
    nc = controller.n_state
    X = ca.SX.sym("X", NX + nc)
    w = ca.SX.sym("w", len(EXOGENOUS_NAMES))
    x, c = X[:NX], X[NX:]
    p = w[3:]
    c_next, u, aux = controller.step(c, x, w[0], w[1], w[2])
    plant = plant_step_function(controller.params, controller.aero, dt, substeps)
    x_next = plant(x, u, p)
    forces = vehicle_model(controller.params, controller.aero).forces(x, u, p)
    out = ca.vertcat(u, aux, forces[5], forces[2], forces[4])
    return ca.Function("hsv_closed_loop_step", [X, w], [ca.vertcat(x_next, c_next), out], ["X", "w"],
                       ["X_next", "out"])


BACKENDS = ("compiled", "vm")


@lru_cache(maxsize=32)
def chunk_function(controller: Controller, chunk: int, substeps: int = 1, backend: str = "compiled") -> ca.Function:
    """``chunk`` closed-loop steps in one call (``mapaccum``): ``(X0, W[n_w x chunk]) -> (X[:, 1..chunk], OUT)``.

    ``backend="compiled"`` returns the same Function as generated C, compiled and cached
    (:func:`hsv_casadi.core.codegen.compiled`); ``"vm"`` evaluates it in CasADi's virtual machine.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    fn = closed_loop_function(controller, substeps).mapaccum("hsv_closed_loop_chunk", chunk)
    if backend == "vm":
        return fn
    return compiled(fn)


@dataclass
class _Accumulator:
    """Running full-rate statistics, updated once per chunk (vectorized)."""

    n: int = 0
    max_V_err: float = 0.0
    t_max_V_err: float = 0.0
    max_gamma_err: float = 0.0
    t_max_gamma_err: float = 0.0
    sum_V_err2: float = 0.0
    sum_gamma_err2: float = 0.0
    max_moment_err: float = 0.0  # |allocated - demanded| control moment, N m (allocator's model)
    sum_moment_err2: float = 0.0
    max_moment_demand: float = 0.0

    def update(self, t, V_err, gamma_err):
        i, j = int(np.argmax(np.abs(V_err))), int(np.argmax(np.abs(gamma_err)))
        if abs(V_err[i]) > self.max_V_err:
            self.max_V_err, self.t_max_V_err = float(abs(V_err[i])), float(t[i])
        if abs(gamma_err[j]) > self.max_gamma_err:
            self.max_gamma_err, self.t_max_gamma_err = float(abs(gamma_err[j])), float(t[j])
        self.sum_V_err2 += float(V_err @ V_err)
        self.sum_gamma_err2 += float(gamma_err @ gamma_err)
        self.n += len(t)

    def update_moment(self, demanded, allocated):
        err = allocated - demanded
        if err.size:
            self.max_moment_err = max(self.max_moment_err, float(np.max(np.abs(err))))
            self.max_moment_demand = max(self.max_moment_demand, float(np.max(np.abs(demanded))))
        self.sum_moment_err2 += float(err @ err)


@dataclass
class RunResult:
    """One closed-loop run: decimated history and full-rate statistics.

    ``history`` maps names (plant states, :data:`OUTPUT_NAMES`, exogenous inputs) to arrays on ``t``.
    """

    t: np.ndarray
    history: dict
    stats: _Accumulator
    minima: dict
    maxima: dict
    saturation_counts: dict
    steps: int
    wall_time_s: float
    compute_time_s: float = 0.0  # of which inside the compiled/VM chunk calls
    diverged: Optional[str] = None  # why and when the run stopped early, if it did
    diverged_at_s: Optional[float] = None  # simulated time of the first bad step, s (None: no divergence)


# Physical envelope beyond which a run is declared diverged (the model and its fits mean nothing there).
DIVERGENCE_LIMITS = {"V": (500.0, 12000.0), "h": (0.0, 100000.0), "alpha": (-0.6, 0.6), "q": (-2.0, 2.0)}


def run_closed_loop(controller: Controller, X0: np.ndarray, exogenous: Callable[[int, int], np.ndarray],
                    n_steps: int, *, chunk: int = 5000, log_every: int = 50, substeps: int = 1,
                    backend: str = "compiled", on_divergence: str = "raise",
                    progress: Optional[Callable[[int, int], None]] = None) -> RunResult:
    """Run ``n_steps`` closed-loop steps from ``X0``.

    Parameters
    ----------
    controller : Controller
        From :func:`hsv_casadi.control.controller.build_controller`.
    X0 : ndarray
        Initial [plant state; controller state].
    exogenous : callable(start, stop) -> ndarray (n_w, stop - start)
        Commands and uncertainty multipliers for steps ``start .. stop - 1``.
    n_steps : int
        Number of controller periods.
    chunk : int
        Steps per compiled call.
    log_every : int
        Keep every ``log_every``-th step in the history (statistics use every step).
    substeps : int
        RK4 steps per controller period.
    backend : str
        ``"compiled"`` (generated C, default) or ``"vm"`` (CasADi virtual machine, for debugging).
    on_divergence : str
        ``"raise"``: raise :class:`SimulationDiverged`; ``"stop"``: return the history up to the
        last good step with :attr:`RunResult.diverged` saying when and where.
    progress : callable(done, total), optional
        Called after each chunk.
    """
    dt = controller.settings.dt
    F = chunk_function(controller, chunk, substeps, backend)
    # Zero-copy evaluation: CasADi is column-major, so an (n x chunk) matrix is a C-order (chunk, n) array.
    X_in = np.asarray(X0, dtype=float).copy()
    W_buf = np.zeros((chunk, F.size1_in(1)))
    X_buf = np.zeros((chunk, F.size1_out(0)))
    OUT_buf = np.zeros((chunk, F.size1_out(1)))
    buf, evaluate = F.buffer()
    for i, a in enumerate((X_in, W_buf)):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate((X_buf, OUT_buf)):
        buf.set_res(i, memoryview(a))
    X = X_in.copy()
    acc = _Accumulator()
    idx = {n: i for i, n in enumerate(OUTPUT_NAMES)}
    kept_t, kept_X, kept_out, kept_w = [np.zeros(1)], [X[:, None]], [], []
    minima = {n: math.inf for n in ("beta_c", "delta_e", "phi")}
    maxima = {n: -math.inf for n in ("beta_c", "delta_e", "phi")}
    sat = {n: 0 for n in ("sat_throttle", "sat_elevator", "sat_nozzle")}
    t_start = time.perf_counter()
    diverged = diverged_at_s = None
    compute = 0.0
    done = 0
    while done < n_steps:
        m = min(chunk, n_steps - done)
        W = exogenous(done, done + m)
        if m < chunk:
            W = np.hstack([W, np.repeat(W[:, -1:], chunk - m, axis=1)])
        X_in[:] = X
        W_buf[:] = W.T
        t0 = time.perf_counter()
        evaluate()
        compute += time.perf_counter() - t0
        Xs, OUT = X_buf.T[:, :m].copy(), OUT_buf.T[:, :m].copy()
        failure = _first_failure(Xs, OUT, done, dt)
        if failure is not None:
            m, diverged_at_s, diverged = failure
            if on_divergence == "raise":
                raise SimulationDiverged(diverged, diverged_at_s)
            # keep the m good steps before the failure
            Xs, OUT, W = Xs[:, :m], OUT[:, :m], W[:, :m]
            n_steps = done + m
            if m == 0:
                break
        t_out = (done + np.arange(m)) * dt  # outputs are at the start of each period
        acc.update(t_out, np.r_[X[0], Xs[0, :-1]] - OUT[idx["V_r"]], np.r_[X[3], Xs[3, :-1]] - OUT[idx["gamma_r"]])
        acc.update_moment(controller.params.pitch_inertia * OUT[idx["delta_M_c"]], OUT[idx["allocated_moment"]])
        for n in minima:
            minima[n] = min(minima[n], float(OUT[idx[n]].min()))
            maxima[n] = max(maxima[n], float(OUT[idx[n]].max()))
        for n in sat:
            sat[n] += int(OUT[idx[n]].sum())
        keep = np.arange(m)[((done + np.arange(m)) % log_every) == 0]
        kept_out.append(OUT[:, keep])
        kept_w.append(W[:, keep])
        keep_x = np.arange(m)[((done + 1 + np.arange(m)) % log_every) == 0]
        kept_X.append(Xs[:, keep_x])
        kept_t.append((done + 1 + keep_x) * dt)
        X = Xs[:, -1]
        done += m
        if progress:
            progress(done, n_steps)
    wall = time.perf_counter() - t_start
    t_states = np.concatenate(kept_t)
    Xh = np.hstack(kept_X)
    OUTh = np.hstack(kept_out)
    Wh = np.hstack(kept_w)
    t_out = np.arange(OUTh.shape[1]) * log_every * dt
    history = {"t": t_out}
    # States sampled on the same grid as the outputs (t = k log_every dt).
    common = np.searchsorted(t_states, t_out - 1e-9 * dt)
    for i, n in enumerate(STATE_NAMES):
        history[n] = Xh[i, common]
    history["theta"] = history["alpha"] + history["gamma"]
    for i, n in enumerate(OUTPUT_NAMES):
        history[n] = OUTh[i]
    for i, n in enumerate(EXOGENOUS_NAMES):
        history[n] = Wh[i]
    history["V_error"] = history["V"] - history["V_r"]
    history["gamma_error"] = history["gamma"] - history["gamma_r"]
    return RunResult(t_out, history, acc, minima, maxima, sat, n_steps, wall, compute, diverged, diverged_at_s)


def _first_failure(Xs: np.ndarray, OUT: np.ndarray, done: int, dt: float):
    """(index, time in s, message) of the first step whose result is NaN/inf or outside the envelope, else None."""
    bad = ~np.isfinite(Xs[:NX])
    for i, name in enumerate(STATE_NAMES):
        lo, hi = DIVERGENCE_LIMITS.get(name, (-math.inf, math.inf))
        with np.errstate(invalid="ignore"):
            bad[i] |= (Xs[i] < lo) | (Xs[i] > hi)
    bad_state = bad.any(axis=0)
    bad_ctrl = ~(np.isfinite(Xs[NX:]).all(axis=0) & np.isfinite(OUT).all(axis=0))
    if not (bad_state.any() or bad_ctrl.any()):
        return None
    k = int(np.argmax(bad_state | bad_ctrl))
    t_bad = (done + k + 1) * dt
    where = f"simulation stopped at t = {t_bad:.4f} s (step {done + k + 1}): "
    if bad_state[k]:
        names = [STATE_NAMES[i] for i in np.flatnonzero(bad[:, k])]
        values = ", ".join(f"{n} = {Xs[STATE_NAMES.index(n), k]:.6g}" for n in names)
        return k, t_bad, where + f"{values} is NaN/inf or outside the model's envelope {DIVERGENCE_LIMITS}"
    return k, t_bad, where + "the controller state or output became NaN/inf"
