"""The exogenous inputs of a run, w = [V_c, gamma_c, kappa_c, p] at every controller step.

``p`` holds the multipliers of the run's parameter set (:mod:`hsv_casadi.core.uncertain`; the
paper's five by default), named by the registry in :func:`exogenous_names`; in a run's history
(and ``histories.npz``) the j-th multiplier is stored as ``p<j>``, as before the registry existed
(:func:`history_names`), so the files of the paper's set keep their keys.

One definition, two evaluators.  :meth:`RunInputs.evaluate` is the definition: the Section 4.1
command steps (:func:`hsv_casadi.control.references.command_steps`), the kappa schedule
(:meth:`sims.scenarios.KappaSchedule.value`) and the Table 1 multipliers linearly interpolated
on their sampling grid (``np.interp``), at t_k = k dt.  :meth:`RunInputs.tables` packs the same
signals for the compiled flight driver (:mod:`sims.driver`), which evaluates them inside the C
loop instead of Python building an 8 x 800,000 array per flight: a piecewise-constant channel is
its breakpoints and levels, and the levels are *computed by the definition* at one time inside
each piece, so the two evaluators agree bit for bit (``tests/test_driver.py`` checks it at
every step of whole flights); the multipliers are ``np.interp``'s own formula, reproduced.

Table layout (float64, read by ``hsv_flight_chunk`` in ``sims/templates/flight_driver.c``)::

    [dt, n_V, T_V[n_V], L_V[n_V + 1], n_g, T_g, L_g, n_k, T_k, L_k,
     n_u, t_u[n_u], p_u[n_u x NP] (row-major), slope[(n_u - 1) x NP] (row-major)]

with NP the number of multipliers (columns of ``p_u``).

Level ``L[j]`` holds for ``T[j-1] <= t < T[j]`` (``T`` sorted, distinct; ``L[0]`` before the first).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hsv_casadi.control.closed_loop_function import COMMAND_NAMES, exogenous_names
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

#: Exogenous inputs per step of the paper's parameter set, in order: commands, kappa command, Table 1 multipliers.
EXOGENOUS_NAMES: tuple[str, ...] = exogenous_names(PAPER_PARAMETERS)


def history_names(parameters: tuple = PAPER_PARAMETERS) -> tuple[str, ...]:
    """Keys of the exogenous inputs in a run's history: the commands, then ``p0``, ``p1``, ... (one per multiplier)."""
    return COMMAND_NAMES + tuple(f"p{i}" for i in range(len(check_parameter_set(parameters))))


@dataclass(frozen=True, eq=False)
class PiecewiseConstant:
    """A signal that changes only at ``breakpoints`` (s): the times and the value the definition gives in each piece."""

    breakpoints: np.ndarray
    levels: np.ndarray  # len(breakpoints) + 1

    @classmethod
    def of(cls, signal: Callable[[np.ndarray], np.ndarray], step_times) -> "PiecewiseConstant":
        """Breakpoints and levels of ``signal(t)``, a sum of steps switching on at ``step_times`` (``t >= T``).

        Each level is ``signal`` evaluated at a time inside its piece (the breakpoint itself opens
        the piece; -inf precedes them all), so it is the value the definition returns there.
        """
        times = np.array(sorted({float(t) for t in step_times}))  # sorted, distinct (np.unique imports numpy.ma: 20 ms)
        probe = np.concatenate(([-np.inf], times))
        return cls(times, np.asarray(signal(probe), dtype=float).copy())


@dataclass(frozen=True, eq=False)
class RunInputs:
    """Exogenous inputs of one run: commands, kappa command and the multipliers' samples (SI units)."""

    dt: float  # controller period, s
    commands: Callable[[np.ndarray], tuple]  # t -> (V_c, gamma_c), the Section 4.1 steps
    V_step_times: tuple
    gamma_step_times: tuple
    kappa: Callable[[np.ndarray], np.ndarray]  # t -> kappa_c
    kappa_step_times: tuple
    t_u: np.ndarray  # multipliers' sampling grid, s
    p_u: np.ndarray  # (len(t_u), NP) samples, NP multipliers
    constant: bool  # all samples equal (nominal and corner runs)

    def evaluate(self, start: int, stop: int) -> np.ndarray:
        """w for steps ``start .. stop - 1``, shape (3 + NP, stop - start): the definition."""
        t = np.arange(start, stop) * self.dt
        V_c, gamma_c = self.commands(t)
        n_p = self.p_u.shape[1]
        if self.constant:  # what np.interp returns for a constant sequence, without the search
            p = np.broadcast_to(self.p_u[0][:, None], (n_p, t.size))
        else:
            p = [np.interp(t, self.t_u, self.p_u[:, j]) for j in range(n_p)]
        return np.vstack([V_c, gamma_c, self.kappa(t), *p])

    def tables(self) -> np.ndarray:
        """The same signals packed for the C driver (layout in the module docstring)."""
        channels = (PiecewiseConstant.of(lambda t: self.commands(t)[0], self.V_step_times),
                    PiecewiseConstant.of(lambda t: self.commands(t)[1], self.gamma_step_times),
                    PiecewiseConstant.of(self.kappa, self.kappa_step_times))
        t_u, p_u = (self.t_u[:1], self.p_u[:1]) if self.constant else (self.t_u, self.p_u)
        t_u = np.ascontiguousarray(t_u, dtype=float)
        p_u = np.ascontiguousarray(p_u, dtype=float)
        # np.interp's slope, element by element: (y[j+1] - y[j]) / (x[j+1] - x[j]).
        slopes = (p_u[1:] - p_u[:-1]) / (t_u[1:] - t_u[:-1])[:, None]
        parts = [[self.dt]]
        for ch in channels:
            parts += [[ch.breakpoints.size], ch.breakpoints, ch.levels]
        parts += [[t_u.size], t_u, p_u.ravel(), slopes.ravel()]
        return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
