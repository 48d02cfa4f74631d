"""The benchmark's reference: the same closed loop as a plain-Python loop, one step per iteration.

It stands for "what a Python user would write": a ``for`` loop over the controller periods
calling a Python function for the controller step and the RK4 plant step.  So that it is the
*same* closed loop (not a re-derivation that might differ), the step function is the closed-loop
step's own operation list (:func:`sims.closed_loop.closed_loop_function`) written out as straight
Python on floats with the ``math`` module, compiled once by ``compile``; CasADi is not called
inside the loop.  Straight scalar Python is faster than numpy on 7-element vectors (each numpy
call costs ~1 us), so the speed-ups quoted against it are conservative.

``numpy=True`` runs the same operation list on NumPy scalars (``np.float64`` arithmetic and NumPy's
``sin``, ``exp``, ``minimum``...): the per-step arithmetic of a NumPy implementation of the loop,
the stand-in for the "plain numpy RK4 loop" of the speed-up requirement (≈ 125 s per flight there)
until the hand-written NumPy implementation (:mod:`hsv_casadi.bench.numpy_reference`).  All three
are timed in the same session by ``hsv bench``.
"""
from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from hsv_casadi.control.controller import build_controller
from hsv_casadi.control.references import command_steps
from sims.closed_loop import closed_loop_function
from sims.scenarios import SCENARIOS, SimulationOptions
from trim import trim

_BINARY = {ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
           ca.OP_LT: "float({0} < {1})", ca.OP_LE: "float({0} <= {1})", ca.OP_EQ: "float({0} == {1})",
           ca.OP_NE: "float({0} != {1})", ca.OP_AND: "float(bool({0}) and bool({1}))",
           ca.OP_OR: "float(bool({0}) or bool({1}))", ca.OP_IF_ELSE_ZERO: "({1} if {0} else 0.0)",
           ca.OP_FMIN: "min({0}, {1})", ca.OP_FMAX: "max({0}, {1})", ca.OP_POW: "{0} ** {1}",
           ca.OP_CONSTPOW: "{0} ** {1}", ca.OP_ATAN2: "atan2({0}, {1})", ca.OP_COPYSIGN: "copysign({0}, {1})"}
_UNARY = {ca.OP_NEG: "-{0}", ca.OP_EXP: "exp({0})", ca.OP_LOG: "log({0})", ca.OP_SQRT: "sqrt({0})",
          ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "2.0 * {0}", ca.OP_SIN: "sin({0})", ca.OP_COS: "cos({0})",
          ca.OP_TAN: "tan({0})", ca.OP_ASIN: "asin({0})", ca.OP_ACOS: "acos({0})", ca.OP_ATAN: "atan({0})",
          ca.OP_NOT: "float(not {0})", ca.OP_FABS: "fabs({0})", ca.OP_FLOOR: "floor({0})", ca.OP_CEIL: "ceil({0})",
          ca.OP_TANH: "tanh({0})", ca.OP_SINH: "sinh({0})", ca.OP_COSH: "cosh({0})", ca.OP_ASSIGN: "{0}",
          ca.OP_SIGN: "(0.0 if {0} == 0 else copysign(1.0, {0}))", ca.OP_INV: "1.0 / {0}"}


def python_step(fn: ca.Function, numpy: bool = False):
    """``fn`` (an SX Function of vector inputs and outputs) as a plain-Python function of float lists.

    With ``numpy`` the inputs are NumPy arrays and every value a NumPy scalar (the same operations).
    """
    lines = [f"def step({', '.join(f'i{k}' for k in range(fn.n_in()))}):"]
    lines += [f"    o{k} = [0.0] * {fn.nnz_out(k)}" for k in range(fn.n_out())]
    for k in range(fn.n_instructions()):
        op, out, arg = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_CONST:
            value = repr(float(fn.instruction_constant(k)))
            lines.append(f"    w{out[0]} = " + (f"float64({value})" if numpy else value))
        elif op == ca.OP_INPUT:
            lines.append(f"    w{out[0]} = i{arg[0]}[{arg[1]}]")
        elif op == ca.OP_OUTPUT:
            lines.append(f"    o{out[0]}[{out[1]}] = w{arg[0]}")
        elif op in _BINARY:
            lines.append(f"    w{out[0]} = " + _BINARY[op].format(f"w{arg[0]}", f"w{arg[1]}"))
        elif op in _UNARY:
            lines.append(f"    w{out[0]} = " + _UNARY[op].format(f"w{arg[0]}"))
        else:
            raise NotImplementedError(f"operation {op} of {fn.name()} has no Python form")
    lines.append(f"    return {', '.join(f'o{k}' for k in range(fn.n_out()))}")
    names = ("exp", "log", "sqrt", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "fabs", "floor", "ceil",
             "tanh", "sinh", "cosh", "copysign")
    if numpy:
        aliases = {"asin": "arcsin", "acos": "arccos", "atan": "arctan", "atan2": "arctan2"}
        namespace = {n: getattr(np, aliases.get(n, n)) for n in names}
        namespace.update(min=np.minimum, max=np.maximum, float=np.float64, float64=np.float64)
    else:
        namespace = {n: getattr(math, n) for n in names}
    exec(compile("\n".join(lines), f"<python step of {fn.name()}>", "exec"), namespace)
    return namespace["step"]


def time_python_loop(duration: float = 2.0, numpy: bool = False) -> dict:
    """Fly nominal ``paper-case2`` for ``duration`` s with the plain-Python loop; time it.

    Returns ``{"simulated_s", "steps", "wall_time_s", "cpu_time_s", "us_per_step", "final_state"}``.

    Parameters
    ----------
    duration : float
        Simulated time, s (the cost is linear in it: one identical step per period).
    numpy : bool
        Run the step on NumPy scalars instead of Python floats (see the module docstring).
    """
    scenario, options = SCENARIOS["paper-case2"], SimulationOptions(nominal=True)
    ref, schedule = scenario.reference, scenario.runs[0]
    ctrl = build_controller(options.controller, options.params, options.aero)
    point = trim(ref.V0, scenario.altitude, ref.gamma0, schedule.initial, params=options.params, aero=options.aero)
    X = np.concatenate([point.x, ctrl.initial_state(point.x, point.u, schedule.initial, ref.V0, ref.gamma0)]).tolist()
    step = python_step(closed_loop_function(ctrl), numpy=numpy)
    dt = options.controller.dt
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    V_c, gamma_c = command_steps(t, ref)
    W = np.column_stack([V_c, gamma_c, schedule.value(t), np.ones((n, 5))])
    W = list(W) if numpy else W.tolist()  # rows as arrays (NumPy scalars when indexed) or float lists
    if numpy:
        X = np.asarray(X)
    c0, t0 = time.process_time(), time.perf_counter()
    for k in range(n):
        X, _ = step(X, W[k])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"simulated_s": n * dt, "steps": n, "wall_time_s": wall, "cpu_time_s": cpu, "us_per_step": 1e6 * wall / n,
            "final_state": X}
