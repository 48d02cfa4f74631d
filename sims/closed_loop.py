"""Sampled-data closed loop: the L1 controller step driving the continuous plant, rolled in chunks.

One closed-loop step of period ``dt``: the controller samples the plant state, produces
[beta_c, delta_e, phi], which is held (zero-order hold) while the plant equations (1), (4)
are integrated over ``dt`` by ``substeps`` classical Runge-Kutta steps with the Table 1
multipliers of that step.  One compiled call rolls a chunk of such steps with the run's
bookkeeping (statistics, divergence monitor, decimation to the log rate) inside the generated
code (:mod:`sims.bookkeeping`) and, for a :class:`~sims.exogenous.RunInputs`, the exogenous inputs
evaluated in C too (:mod:`sims.driver`); Python touches each chunk once (the accumulated vector
and the logged samples out, progress).
"""
from __future__ import annotations

import math
import time
import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Optional, Union

import casadi as ca
import numpy as np

from hsv_casadi.control.closed_loop_function import closed_loop_function, exogenous_names
from hsv_casadi.control.controller import Controller
from hsv_casadi.core.errors import HsvError
from hsv_casadi.core.model import NX, STATE_NAMES
from hsv_casadi.core.options import BACKENDS, check_choice
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

from .bookkeeping import CONTROL_NAMES, DIVERGENCE_LIMITS, OUTPUT_NAMES, SATURATION_NAMES, STAT_NAMES, interval_chunk
from .driver import flight_library
from .exogenous import EXOGENOUS_NAMES, RunInputs, history_names

# Defined in the layers below; imported from here by callers of the closed loop.
__all__ = ["EXOGENOUS_NAMES", "OUTPUT_NAMES", "RunResult", "SimulationDiverged", "closed_loop_function",
           "initial_accumulator", "plant_step_function", "run_closed_loop", "vm_chunk_function"]


class SimulationDiverged(HsvError, RuntimeError):
    """The plant state became NaN/inf or left its physical range; the message says when and where.

    ``time_s`` holds the simulated time of the first bad step, s (None if unknown).
    """

    def __init__(self, message: str, time_s: Optional[float] = None):
        super().__init__(message)
        self.time_s = time_s


@lru_cache(maxsize=32)
def vm_chunk_function(controller: Controller, n_intervals: int, log_every: int, substeps: int = 1,
                      parameters: tuple = PAPER_PARAMETERS) -> ca.Function:
    """``n_intervals`` log intervals of ``log_every`` steps in one call of CasADi's virtual machine (``backend="vm"``).

    ``(Z0, W[n_w x n_intervals log_every]) -> (Z after each interval, sample at each interval's start)``:
    the same step Functions as the compiled flight (:mod:`sims.driver`), rolled by ``fold`` and
    ``mapaccum`` instead of the C driver; for debugging and as the compiled flight's reference.
    """
    return interval_chunk(controller, len(exogenous_names(parameters)), n_intervals, log_every, substeps, parameters)


@dataclass(frozen=True)
class _Accumulator:
    """Full-rate statistics of a run (accumulated step by step in the generated code)."""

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


@dataclass(frozen=True)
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


def run_closed_loop(controller: Controller, X0: np.ndarray, exogenous: Union[RunInputs, Callable[[int, int], np.ndarray]],
                    n_steps: int, *, chunk: int = 5000,
                    log_every: int = 50, substeps: int = 1, backend: str = "compiled", on_divergence: str = "raise",
                    progress: Optional[Callable[[int, int], None]] = None,
                    parameters: tuple = PAPER_PARAMETERS) -> RunResult:
    """Run ``n_steps`` closed-loop steps from ``X0``.

    Parameters
    ----------
    controller : Controller
        From :func:`hsv_casadi.control.controller.build_controller`.
    X0 : ndarray
        Initial [plant state; controller state].
    exogenous : RunInputs or callable(start, stop) -> ndarray (n_w, stop - start)
        Commands and uncertainty multipliers for steps ``start .. stop - 1``.  A
        :class:`~sims.exogenous.RunInputs` is evaluated inside the compiled flight; a callable is
        called per chunk.
    n_steps : int
        Number of controller periods.
    chunk : int
        Steps per compiled call (rounded down to whole log intervals, at least one).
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
    parameters : tuple of str
        The plant's uncertain parameters (default: the paper's five): the multipliers in ``w[3:]``.
    """
    check_choice("backend", backend, BACKENDS)
    parameters = check_parameter_set(parameters)
    if isinstance(exogenous, RunInputs) and exogenous.p_u.shape[1] != len(parameters):
        raise ValueError(f"the run's inputs hold {exogenous.p_u.shape[1]} multipliers; the parameter set has "
                         f"{len(parameters)} ({', '.join(parameters)})")
    dt = controller.settings.dt
    n_int = max(1, chunk // log_every)
    steps_per_call = n_int * log_every
    evaluate = exogenous.evaluate if isinstance(exogenous, RunInputs) else exogenous
    nX = NX + controller.n_state
    si = {n: nX + i for i, n in enumerate(STAT_NAMES)}
    Z = initial_accumulator(controller, X0, n_steps)
    call = (_compiled_call(controller, substeps, exogenous, evaluate, n_int, log_every, parameters)
            if backend == "compiled" else _vm_call(controller, substeps, evaluate, n_int, log_every, parameters))
    kept_samples, kept_w = [], []
    t_start = time.perf_counter()
    diverged = diverged_at_s = None
    compute = 0.0
    done = 0
    while done < n_steps:
        m = min(steps_per_call, n_steps - done)
        Z[si["k"]] = float(done)
        Z_start = Z.copy()
        t0 = time.perf_counter()
        Z_hist, samples, w = call(Z, done, m)  # Z updated in place
        compute += time.perf_counter() - t0
        if Z[si["alive"]] == 0.0:
            bad = int(Z[si["bad_step"]])
            diverged_at_s = (bad + 1) * dt
            j = (bad - done) // log_every  # the failing interval starts from Z_hist[j - 1]
            first = done + j * log_every
            diverged = _divergence_message(controller, substeps, (Z_hist[j - 1] if j else Z_start)[:nX],
                                           evaluate(first, bad + 1), first, bad, dt, parameters)
            if on_divergence == "raise":
                raise SimulationDiverged(diverged, diverged_at_s)
            m = bad - done  # keep the steps before the failure
            n_steps = bad
        kept = -(-m // log_every)  # intervals starting before the end
        kept_samples.append(samples[:kept].copy())
        kept_w.append(w[:kept].T.copy())
        done += m
        if progress:
            progress(done, n_steps)
        if diverged:
            break
    wall = time.perf_counter() - t_start
    return _result(Z, si, kept_samples, kept_w, log_every, dt, n_steps, wall, compute, diverged, diverged_at_s,
                   history_names(parameters))


def initial_accumulator(controller: Controller, X0: np.ndarray, n_steps: int) -> np.ndarray:
    """``Z`` at step 0 (:mod:`sims.bookkeeping`): ``X0``, the run alive, ``n_steps`` to count, empty statistics."""
    nX = NX + controller.n_state
    si = {n: nX + i for i, n in enumerate(STAT_NAMES)}
    Z = np.zeros(nX + len(STAT_NAMES))
    Z[:nX] = np.asarray(X0, dtype=float)
    Z[si["alive"]], Z[si["n_end"]], Z[si["bad_step"]] = 1.0, float(n_steps), -1.0
    for n in CONTROL_NAMES:
        Z[si[f"min_{n}"]], Z[si[f"max_{n}"]] = math.inf, -math.inf
    return Z


def _compiled_call(controller: Controller, substeps: int, exogenous, evaluate, n_int: int, log_every: int,
                   parameters: tuple):
    """``call(Z, start, m) -> (Z after each interval, samples, w of each sample)`` on the compiled flight."""
    lib = flight_library(controller, substeps, parameters)
    tables = exogenous.tables() if isinstance(exogenous, RunInputs) else None
    Z_hist = np.zeros((n_int, lib.n_Z))
    out = np.zeros((n_int, lib.n_sample + lib.n_w))

    def call(Z, start, m):
        W = None if tables is not None else np.ascontiguousarray(_inputs(evaluate, start, m, lib.n_w, parameters).T)
        lib.run(Z, start, m, log_every, W, tables, Z_hist, out)
        return Z_hist, out[:, :lib.n_sample], out[:, lib.n_sample:]

    return call


def _inputs(evaluate, start: int, m: int, n_w: int, parameters: tuple = PAPER_PARAMETERS) -> np.ndarray:
    """``evaluate(start, start + m)`` as floats, checked to have the shape (n_w, m) the loop reads."""
    W = np.asarray(evaluate(start, start + m), dtype=float)
    if W.shape != (n_w, m):
        raise ValueError(f"exogenous({start}, {start + m}) returned shape {W.shape}; expected ({n_w}, {m}): "
                         f"one row per input {exogenous_names(parameters)}, one column per step")
    return W


def _vm_call(controller: Controller, substeps: int, evaluate, n_int: int, log_every: int, parameters: tuple):
    """The same ``call`` in CasADi's virtual machine: whole padded chunks of ``n_int`` intervals."""
    F = vm_chunk_function(controller, n_int, log_every, substeps, parameters)
    steps = n_int * log_every
    # Zero-copy evaluation: CasADi is column-major, so an (n x m) matrix is a C-order (m, n) array.
    Z_in, W_buf = np.zeros(F.size1_in(0)), np.zeros((steps, F.size1_in(1)))
    Z_buf, S_buf = np.zeros((n_int, F.size1_out(0))), np.zeros((n_int, F.size1_out(1)))
    buf, run = F.buffer()
    for i, a in enumerate((Z_in, W_buf)):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate((Z_buf, S_buf)):
        buf.set_res(i, memoryview(a))

    def call(Z, start, m, buf=buf):  # buf must outlive every run(): it holds the evaluation's memory
        W = _inputs(evaluate, start, m, F.size1_in(1), parameters)
        W_buf[:m] = W.T
        W_buf[m:] = W[:, -1]  # padding of the last call: run, but not counted (k >= n_end)
        Z_in[:] = Z
        run()
        Z[:] = Z_buf[-1]
        return Z_buf, S_buf, W_buf[::log_every]

    return call


def _result(Z, si, kept_samples, kept_w, log_every, dt, n_steps, wall, compute, diverged, diverged_at_s,
            w_names: tuple) -> RunResult:
    stat = {n: float(Z[i]) for n, i in si.items()}
    acc = _Accumulator(**{f.name: (int(stat[f.name]) if f.name == "n" else stat[f.name])
                          for f in dataclasses.fields(_Accumulator)})
    samples = np.vstack(kept_samples).T if kept_samples else np.zeros((NX + len(OUTPUT_NAMES), 0))
    Wh = np.hstack(kept_w)
    t_out = np.arange(samples.shape[1]) * log_every * dt
    history = {"t": t_out}
    for i, n in enumerate(STATE_NAMES):  # the plant state at each sample's start
        history[n] = samples[i]
    history["theta"] = history["alpha"] + history["gamma"]
    for i, n in enumerate(OUTPUT_NAMES):
        history[n] = samples[NX + i]
    for i, n in enumerate(w_names):  # the multipliers as p0, p1, ... (the keys histories.npz has always had)
        history[n] = Wh[i]
    history["V_error"] = history["V"] - history["V_r"]
    history["gamma_error"] = history["gamma"] - history["gamma_r"]
    minima = {n: stat[f"min_{n}"] for n in CONTROL_NAMES}
    maxima = {n: stat[f"max_{n}"] for n in CONTROL_NAMES}
    sat = {n: int(stat[n]) for n in SATURATION_NAMES}
    return RunResult(t_out, history, acc, minima, maxima, sat, n_steps, wall, compute, diverged, diverged_at_s)


def _divergence_message(controller: Controller, substeps: int, X_start: np.ndarray, W: np.ndarray, first: int,
                        bad: int, dt: float, parameters: tuple = PAPER_PARAMETERS) -> str:
    """Why step ``bad`` failed: replay steps ``first .. bad`` (at most one log interval) from ``X_start``
    with the plain step in CasADi's VM and name the states that are NaN/inf or outside the envelope."""
    where = f"simulation stopped at t = {(bad + 1) * dt:.4f} s (step {bad + 1}): "
    step = closed_loop_function(controller, substeps, parameters)
    X = np.asarray(X_start, dtype=float)
    for j in range(bad - first + 1):
        X_next, out = (np.asarray(v).ravel() for v in step(X, W[:, j]))
        X = X_next
    with np.errstate(invalid="ignore"):
        names = [n for i, n in enumerate(STATE_NAMES)
                 if not (np.isfinite(X[i]) and DIVERGENCE_LIMITS.get(n, (-math.inf, math.inf))[0] <= X[i]
                         <= DIVERGENCE_LIMITS.get(n, (-math.inf, math.inf))[1])]
    if not names:
        return where + "the controller state or output became NaN/inf"
    values = ", ".join(f"{n} = {X[STATE_NAMES.index(n)]:.6g}" for n in names)
    return where + f"{values} is NaN/inf or outside the model's envelope {DIVERGENCE_LIMITS}"
