"""Loops of the real controller at a trim, linearized by AD, and their margins (issue 22).

For a registered controller (``baseline``, ``l1``, ``l1-scheduled``, :mod:`hsv_casadi.core.registry`)
at a trim point:

1. the controller is built (the baseline at its ``design`` trim), and its state at rest on the trim
   is found: ``Controller.initial_state`` (exact for the L1 loops and for the baseline at its own
   design trim), polished by Gauss-Newton on c_next = c, u = u0 (the baseline's integrators away from
   its design trim).  No rest state: the loop is reported as not representable;
2. the step Function ``(c, x, V_c, gamma_c, kappa_c) -> (c_next, u, aux)`` is linearized by CasADi
   about that rest state with the commands at their trim values, so every term of the generated
   step is in the loop (the adaptation laws, the predictors, D(s), the allocation's q_bar and T);
3. the plant is the 7-state Jacobian linearization discretized by exact zero-order hold at the
   controller period (:func:`hsv_casadi.core.lti.discretize`): the sampled-data loop is exact, with
   the controller computing u_k from x_k and the plant holding it over [k, k + 1), as
   :func:`hsv_casadi.control.closed_loop_function.closed_loop_function` does (a test checks the
   poles against that Function's Jacobian);
4. the loop is broken at one point, the others closed, and :func:`loop_margins` gives its margins;
   :func:`closed_loop` keeps every loop closed and gives the poles (``hsv l1-check``'s closed-loop row).

Break points (:data:`LOOPS`): each actuator input (``elevator`` at delta_e, ``nozzle`` at phi,
``throttle`` at beta_c): the plant's input is cut from the controller's command, L = -(command /
injected input); the output of the flight-path loop (``flight_path`` at theta_c: the step's internal
signal theta_c is cut, :func:`cut_signal`); and the classical inner ``pitch`` loop: broken at delta_e
with the outer loops open (theta_c frozen at its rest value and the throttle held at trim), the loop
of :mod:`hsv_casadi.control.pitch_margins`.

Not representable (``status`` other than ``"ok"``): an actuator saturated at the rest point, an
adaptive estimate outside its projection's inner set (the projection is active, one-sided), or no
rest state.  An estimate whose own trim value lies outside its projection bounds (the velocity
loop's omega_hat at 49 km) is reported as such by default; with ``estimates="projected"`` it is held on
the edge of its inner set, as the projection holds it in flight, the rest state solved around it,
and the loop's notes say so.  A closed loop with a pole outside the unit disc is ``"unstable"`` (no margins).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Optional

import casadi as ca
import numpy as np

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.linearize import linearize_trim
from hsv_casadi.core.lti import discretize
from hsv_casadi.core.model import INPUT_NAMES, NX, vehicle_model
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.registry import controller_entry, unknown_name_message

from .controller import AUX_NAMES, Controller, ControllerSettings
from .loop_margins import LoopMargins, closed_loop_poles, frequency_response, loop_margins, neutral_poles


@dataclass(frozen=True)
class LoopSpec:
    """Where a loop is broken (``break_at``) and which signals are held at their rest values (``held``)."""

    name: str
    break_at: str
    held: tuple = ()
    description: str = ""


#: Every loop ``hsv margins`` can break, by name.
LOOPS: dict = {s.name: s for s in (
    LoopSpec("elevator", "delta_e", (), "at the elevator input, every other loop closed"),
    LoopSpec("nozzle", "phi", (), "at the nozzle input, every other loop closed"),
    LoopSpec("throttle", "beta_c", (), "at the throttle input, every other loop closed"),
    LoopSpec("flight_path", "theta_c", (), "at the flight-path loop's output theta_c, every other loop closed"),
    LoopSpec("pitch", "delta_e", ("theta_c", "beta_c"),
             "inner pitch loop at the elevator input, theta_c frozen and the throttle held at trim"),
)}
#: The break points (``--break-at``): the actuator inputs and the internal signals that can be cut.
BREAK_POINTS: tuple = INPUT_NAMES + ("theta_c",)
_CUTTABLE = ("theta_c",)
#: Where the adaptive estimates rest (:func:`rest_linearization`).
#: The status of a trim at which the controller's state cannot rest (e.g. an uncertain vehicle's trim at kappa > 0,
#: whose moment split uses the true elevator power while the controller's uses the nominal one).
NO_REST_STATE = "not representable: the controller has no rest state at this trim"
ESTIMATES = ("trim", "projected")  # internal signals of the step (AUX_NAMES) a loop can be broken at or hold


@dataclass(frozen=True)
class SampledLoop:
    """One broken sampled-data loop: L(z) = C (zI - A)^-1 B (no feedthrough), closed by v = -L v.

    ``status`` is ``"ok"`` or why the linearization does not represent the loop; ``margins`` is None
    then.  ``A, B, C`` are in the states [plant x (7); controller c].
    """

    controller: str
    loop: LoopSpec
    dt: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    status: str = "ok"
    margins: Optional[LoopMargins] = None
    notes: tuple = field(default_factory=tuple)

    def to_statespace(self):
        """L as a discrete python-control ``StateSpace`` (input ``<break>_in``, output ``<break>_fb``)."""
        from hsv_casadi.core.linearize import python_control  # noqa: PLC0415

        control = python_control()
        b = self.loop.break_at
        return control.ss(self.A, self.B, self.C, np.zeros((1, 1)), dt=self.dt, inputs=[f"{b}_in"],
                          outputs=[f"{b}_fb"], name=f"{self.controller.replace('-', '_')}_{self.loop.name}")

    def to_dict(self) -> dict:
        return {"controller": self.controller, "loop": self.loop.name, "break_at": self.loop.break_at,
                "held": list(self.loop.held), "dt": self.dt, "status": self.status,
                "notes": list(self.notes), "margins": None if self.margins is None else self.margins.to_dict()}


def loop_spec(name: str) -> LoopSpec:
    """The loop of this name; an unknown one raises one line listing the valid names."""
    if name not in LOOPS:
        raise InputRangeError(unknown_name_message("loop", name, tuple(LOOPS)))
    return LOOPS[name]


def loops_at(break_at: str) -> tuple:
    """The loops broken at ``break_at`` (one of :data:`BREAK_POINTS`)."""
    if break_at not in BREAK_POINTS:
        raise InputRangeError(unknown_name_message("break point", break_at, BREAK_POINTS))
    return tuple(s for s in LOOPS.values() if s.break_at == break_at)


# ---------------------------------------------------------------------------------------------
# Cutting an internal signal of an SX step Function
# ---------------------------------------------------------------------------------------------

def cut_signal(fn: ca.Function, output: int, index: int) -> ca.Function:
    """``fn`` with one more input: the node that produces output ``output``[``index``] replaced by it.

    The SX algorithm of ``fn`` is replayed instruction by instruction; the instruction whose result
    is that output element is replaced by the new input, so every use of the signal inside ``fn``
    (the loops downstream of it) sees the new input while the output itself still reports the value
    computed upstream.  ``fn`` must be an SX Function (the controllers' steps are).
    """
    ins = fn.sx_in()
    n = fn.n_instructions()
    ids = [fn.instruction_id(k) for k in range(n)]
    inputs = [fn.instruction_input(k) for k in range(n)]
    outputs = [fn.instruction_output(k) for k in range(n)]
    producer, target = {}, None
    for k in range(n):
        if ids[k] == ca.OP_OUTPUT:
            if outputs[k] == [output, index]:
                target = producer.get(inputs[k][0])
        else:
            producer[outputs[k][0]] = k
    if target is None or ids[target] == ca.OP_INPUT:
        raise ValueError(f"output {output}[{index}] of {fn.name()} is not computed inside it (nothing to cut)")
    cut = ca.SX.sym("cut")
    work, outs = {}, [ca.SX.zeros(fn.sparsity_out(i)) for i in range(fn.n_out())]
    computed = None
    calls = fn.instructions_sx() if ca.OP_CALL in ids else None
    for k in range(n):
        op, i, o = ids[k], inputs[k], outputs[k]
        if op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[i[0]]
            continue
        if op == ca.OP_CONST:
            v = ca.SX(fn.instruction_constant(k))
        elif op == ca.OP_INPUT:
            v = ins[i[0]][i[1]]
        elif op == ca.OP_CALL:  # an embedded Function (an interpolant): call it on the replayed arguments
            called = calls[k].which_function()
            if not all(called.numel_in(j) == 1 for j in range(called.n_in())) or called.n_in() != len(i):
                raise ValueError(f"instruction {k} of {fn.name()} calls {called.name()} with non-scalar arguments")
            res = called(*[work[j] for j in i])
            res = res if isinstance(res, (list, tuple)) else [res]
            for j, slot in enumerate(o):
                if slot >= 0:
                    work[slot] = res[j]
            if k == target:
                raise ValueError(f"output {output}[{index}] of {fn.name()} is a call's result: cut it downstream")
            continue
        elif len(i) == 2:
            v = ca.SX.binary(op, work[i[0]], work[i[1]])
        elif len(i) == 1:
            v = ca.SX.unary(op, work[i[0]])
        else:
            raise ValueError(f"instruction {k} of {fn.name()} (op {op}) cannot be replayed")
        if k == target:
            computed, v = v, cut
        work[o[0]] = v
    # The cut output element reports the upstream value (what the loop upstream commands).
    outs[output][index] = computed
    return ca.Function(f"{fn.name()}_cut", ins + [cut], outs, fn.name_in() + ["cut"], fn.name_out())


# ---------------------------------------------------------------------------------------------
# The controller at rest and its Jacobians
# ---------------------------------------------------------------------------------------------

def build(controller: str, point, design=None, settings: ControllerSettings = ControllerSettings(),
          params: VehicleParams = VehicleParams(), aero: AeroCoefficients = AeroCoefficients(),
          kind_settings=None) -> Controller:
    """The registered controller, built as a run at ``design`` (default ``point``) builds it."""
    entry = controller_entry(controller)
    return entry.build_function()(settings, params, aero, point=point if design is None else design,
                                  kind_settings=kind_settings)


@lru_cache(maxsize=16)
def _jacobians(ctrl: Controller, cuts: tuple) -> ca.Function:
    """``(c, x, V_c, gamma_c, kappa_c, cut...) -> (c_next, u, aux, d[c_next; u; cut_out]/d[c; x; cut_in])``."""
    if len(cuts) > 1:
        raise ValueError(f"one internal signal can be cut, not {len(cuts)}")
    fn = cut_signal(ctrl.step, 2, AUX_NAMES.index(cuts[0])) if cuts else ctrl.step
    syms = fn.sx_in()
    c_next, u, aux = fn(*syms)
    produced = ca.vertcat(*[aux[AUX_NAMES.index(n)] for n in cuts]) if cuts else ca.SX(0, 1)
    out = ca.vertcat(c_next, u, produced)
    wrt = ca.vertcat(syms[0], syms[1], *syms[5:])
    return ca.Function("loop_jacobians", syms, [c_next, u, aux, ca.jacobian(out, wrt)])


@dataclass(frozen=True)
class RestLinearization:
    """The controller at rest on a trim and its Jacobian (module doc); ``status`` "ok" or why not."""

    c0: np.ndarray
    cut_values: np.ndarray
    jacobian: np.ndarray  # rows [c_next; u; cut outputs], columns [c; x; cut inputs], c without constant parts
    aux: np.ndarray
    status: str
    notes: tuple

    @property
    def n_state(self) -> int:
        """The controller states the Jacobian represents (the controller's ``dynamic_indices``); 0 without one."""
        return self.jacobian.shape[0] - 3 - self.cut_values.size if self.jacobian.size else 0


def rest_linearization(ctrl: Controller, point, cuts: tuple = (), estimates: str = "trim") -> RestLinearization:
    """Rest state of ``ctrl`` on ``point`` (commands V, gamma, kappa of the trim) and the Jacobian there.

    ``estimates``: ``"trim"`` (the controller's own initial state; an estimate outside its projection's
    inner set is reported, not linearized) or ``"projected"`` (such an estimate held on the inner
    set's edge, as the projection holds it in flight, and noted).  The controller's ``constant_parts``
    (a design held as state) keep their initial values and are left out of the Jacobian.
    """
    J = _jacobians(ctrl, cuts)
    nc = ctrl.n_state
    x0, u0 = np.asarray(point.x, float), np.asarray(point.u, float)
    cmd = (float(point.V), float(point.gamma), float(point.kappa))
    notes = []
    pinned: list = []
    c = np.asarray(ctrl.init(x0, u0, float(point.kappa), float(point.V), float(point.gamma)), float).ravel()
    if estimates == "projected":
        # In flight the projection holds every estimate inside its bounds: the rest state with each
        # estimate whose own trim value lies outside the inner set on that set's edge (where Proj is
        # smooth to first order at rest), the rest of the state solved for rest.
        pinned, moved = _onto_inner_sets(ctrl, c)
        notes += moved
    elif estimates != "trim":
        raise InputRangeError(unknown_name_message("estimates", estimates, ESTIMATES))
    dynamic = ctrl.dynamic_indices()
    held = sorted({*pinned, *ctrl.constant_indices().tolist()})  # and the design as built
    try:
        ctrl.initial_state(x0, u0, point.kappa, point.V, point.gamma) if not pinned else None
    except InputRangeError as e:
        return RestLinearization(c, np.zeros(0), np.zeros((0, 0)), np.zeros(0),
                                 f"not representable: projection active at the trim ({e}; "
                                 "estimates='projected' holds it on the projection's edge)", ())
    # The cut signals' rest values: what the upstream loop commands at rest.
    full = _jacobians(ctrl, ())
    cut_vals = lambda cc: np.array([float(np.asarray(full(cc, x0, *cmd)[2]).ravel()[AUX_NAMES.index(n)]) for n in cuts])  # noqa: E731

    def residual(cc):
        cn, u, _, _ = (np.asarray(v, float) for v in J(cc, x0, *cmd, *cut_vals(cc)))
        return np.r_[cn.ravel() - cc, u.ravel() - u0]

    r = residual(c)
    scale = np.r_[np.maximum(np.abs(c), 1.0), np.maximum(np.abs(u0), 1e-3)]
    if np.max(np.abs(r) / scale) > 1e-10:
        for _ in range(8):  # Gauss-Newton on the controller state (the baseline off its design trim)
            Jc = np.asarray(full(c, x0, *cmd)[3], float)[:nc + 3, :nc] - np.vstack([np.eye(nc), np.zeros((3, nc))])
            Jc[:, held] = 0.0  # estimates held on their projection edge, constant parts as built
            c = c - np.linalg.lstsq(Jc, r, rcond=None)[0]
            r = residual(c)
            if np.max(np.abs(r) / scale) <= 1e-10:
                break
        notes.append("rest state solved by Gauss-Newton (not the controller's own initial state)")
    cv = cut_vals(c)
    _, _, aux, jac = (np.asarray(v, float) for v in J(c, x0, *cmd, *cv))
    aux = aux.ravel()
    if dynamic.size < nc:  # constant parts: their rows are the identity, their columns fixed values
        rows, cols = np.r_[dynamic, nc:jac.shape[0]], np.r_[dynamic, nc:jac.shape[1]]
        jac = jac[np.ix_(rows, cols)]
    if np.max(np.abs(r) / scale) > 1e-8:
        return RestLinearization(c, cv, jac, aux, f"{NO_REST_STATE} (residual {np.max(np.abs(r) / scale):.2g})",
                                 tuple(notes))
    saturated = [n for n in ("sat_throttle", "sat_elevator", "sat_nozzle") if aux[AUX_NAMES.index(n)] > 0.5]
    if saturated:
        return RestLinearization(c, cv, jac, aux, "not representable: actuator saturated at the trim ("
                                 + ", ".join(s.removeprefix("sat_") for s in saturated) + ")", tuple(notes))
    active = _active_projections(ctrl, c)
    if active:
        return RestLinearization(c, cv, jac, aux, "not representable: projection active at the trim ("
                                 + ", ".join(active) + ")", tuple(notes))
    return RestLinearization(c, cv, jac, aux, "ok", tuple(notes))


def _onto_inner_sets(ctrl: Controller, c: np.ndarray) -> tuple:
    """Move every estimate outside its projection's inner set onto the set's edge (in place); ``(indices, notes)``."""
    pinned, notes = [], []
    for name, ls in ctrl.loops.items():
        b = ls.design.bounds
        for label in ("omega", "chi", "sigma"):
            lo, hi = getattr(b, label)
            centre, half = 0.5 * hi + 0.5 * lo, (0.5 * hi - 0.5 * lo) / np.sqrt(1.0 + b.epsilon) * (1 - 1e-9)
            i = ctrl.layout[f"{name}.{label}"].start
            value = float(c[i])
            if abs(value - centre) > half:
                c[i] = centre + np.sign(value - centre) * half
                pinned.append(i)
                notes.append(f"{name}.{label}_hat held at {c[i]:.4g}, the edge of its projection's inner set "
                             f"(its trim value {value:.4g} lies outside it; bounds [{lo:g}, {hi:g}])")
    return pinned, notes


def _active_projections(ctrl: Controller, c: np.ndarray) -> list:
    """The adaptive estimates outside their projection's inner set (f > 0, :func:`hsv_casadi.control.l1.projection`)."""
    active = []
    for name, ls in ctrl.loops.items():
        b = ls.design.bounds
        for label in ("omega", "chi", "sigma"):
            lo, hi = getattr(b, label)
            z = (float(c[ctrl.layout[f"{name}.{label}"]][0]) - (0.5 * hi + 0.5 * lo)) / (0.5 * hi - 0.5 * lo)
            if ((1.0 + b.epsilon) * z * z - 1.0) / b.epsilon > 0:
                active.append(f"{name}.{label}_hat")
    return active


# ---------------------------------------------------------------------------------------------
# The broken loop
# ---------------------------------------------------------------------------------------------

def sampled_loop(controller: str, point, loop: str = "elevator", design=None,
                 settings: ControllerSettings = ControllerSettings(), params: VehicleParams = VehicleParams(),
                 aero: AeroCoefficients = AeroCoefficients(), kind_settings=None, parameters=None,
                 estimates: str = "trim") -> SampledLoop:
    """The sampled-data loop of ``controller`` at the trim ``point`` broken as ``loop`` (:data:`LOOPS`), with margins.

    Parameters
    ----------
    controller : str
        A registered controller name.
    point : trim.TrimPoint
        The trim (plant state and input, commands V, gamma, kappa).
    loop : str
        A name of :data:`LOOPS`.
    design : trim.TrimPoint, optional
        Where a controller that needs a trim (the baseline) is designed; ``point`` by default.
    settings : ControllerSettings
        Period and loop designs.
    params, aero :
        The vehicle (plant and controller's model).
    kind_settings : optional
        The controller's own settings (registry).
    parameters : tuple of str, optional
        The plant's parameter set (the trim's ``p``); the paper's five by default.
    estimates : str
        ``"trim"`` or ``"projected"``: where the adaptive estimates rest (:func:`rest_linearization`).
    """
    spec = loop_spec(loop)
    ctrl = build(controller, point, design, settings, params, aero, kind_settings)
    cuts = tuple(n for n in (spec.break_at, *spec.held) if n in _CUTTABLE)
    rest = rest_linearization(ctrl, point, cuts, estimates)
    dt = ctrl.settings.dt
    nc = rest.n_state
    empty = np.zeros((0, 0))
    if rest.status != "ok":
        return SampledLoop(controller, spec, dt, empty, empty, empty, rest.status, None, rest.notes)
    Ad, Bd = _sampled_plant(point, params, aero, parameters, dt)
    A, B, C = broken_loop(rest.jacobian, Ad, Bd, nc, cuts, spec)
    margins = loop_margins(A, B, C, 0.0, dt)
    notes = rest.notes
    if not margins.closed_loop_stable:
        z = closed_loop_poles(A, B, C, 0.0)
        worst = complex(z[np.argmax(np.abs(z))])
        s = np.log(worst) / dt
        notes += (f"closed loop unstable: pole z = {worst.real:.9g}{worst.imag:+.3g}j, s = {s.real:.3g}"
                  f"{s.imag:+.3g}j 1/s (time to double {np.log(2) / s.real:.4g} s)",)
        return SampledLoop(controller, spec, dt, A, B, C, "unstable", None, notes)
    probe = frequency_response(A, B, C, 0.0, np.logspace(-3, np.log10(np.pi / dt), 7)[:-1], dt)
    if np.abs(probe).max() < 1e-12:
        notes += ("L = 0: the controller's command does not respond at this break (e.g. the nozzle at kappa = 0)",)
    return SampledLoop(controller, spec, dt, A, B, C, "ok", margins, notes)


def _sampled_plant(point, params: VehicleParams, aero: AeroCoefficients, parameters, dt: float) -> tuple:
    """``(Ad, Bd)``: the plant's Jacobian linearization at ``point`` discretized by exact zero-order hold."""
    model = vehicle_model(params, aero) if parameters is None else vehicle_model(params, aero, parameters)
    lin = linearize_trim(point, model)
    Ad, Bd, _, _ = discretize(lin.A, lin.B, np.zeros((1, NX)), np.zeros((1, 3)), dt)
    return Ad, Bd


def broken_loop(jac: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, nc: int, cuts: tuple, spec: LoopSpec) -> tuple:
    """``(A, B, C)`` of L for the controller Jacobian ``jac`` (rows [c_next; u; cut out], columns [c; x; cut in]).

    States [x; c].  The controller: c+ = Ac c + Bc x + Gc w, u = Cc c + Dc x + Gu w, with w the cut
    signals' inputs and y = Hc c + Hx x their upstream values.  A held signal or input keeps its rest
    value (deviation 0); the closed channels feed back; the broken one takes the injected v, and L
    is minus the controller's response at the break.
    """
    nx = Ad.shape[0]
    m = len(cuts)
    Jc, Jx, Jw = jac[:, :nc], jac[:, nc:nc + nx], jac[:, nc + nx:]
    rc, ru, ry = slice(0, nc), slice(nc, nc + 3), slice(nc + 3, nc + 3 + m)
    n = nx + nc
    # The cut signals: w = y (closed) or 0 (held) or v (the break).
    Kw = np.zeros((m, n))  # w = Kw z + ew v
    ew = np.zeros((m, 1))
    for j, name in enumerate(cuts):
        if name == spec.break_at:
            ew[j, 0] = 1.0
        elif name not in spec.held:
            Kw[j, :nx], Kw[j, nx:] = Jx[ry][j], Jc[ry][j]
    # Controller outputs as functions of z = [x; c] and v.
    U_z = np.hstack([Jx[ru], Jc[ru]]) + Jw[ru] @ Kw
    U_v = Jw[ru] @ ew
    Cn_z = np.hstack([Jx[rc], Jc[rc]]) + Jw[rc] @ Kw
    Cn_v = Jw[rc] @ ew
    # Plant inputs: closed channels take the command, held ones keep trim, the broken one takes v.
    P = np.diag([0.0 if (name in spec.held or name == spec.break_at) else 1.0 for name in INPUT_NAMES])
    e = np.array([[1.0] if name == spec.break_at else [0.0] for name in INPUT_NAMES])
    X_z = np.hstack([Ad, np.zeros((nx, nc))]) + Bd @ P @ U_z
    X_v = Bd @ P @ U_v + Bd @ e
    A = np.vstack([X_z, Cn_z])
    B = np.vstack([X_v, Cn_v])
    if spec.break_at in INPUT_NAMES:
        j = INPUT_NAMES.index(spec.break_at)
        C_out, D_out = U_z[j:j + 1], U_v[j:j + 1]
    else:
        j = cuts.index(spec.break_at)
        C_out = np.hstack([Jx[ry][j:j + 1], Jc[ry][j:j + 1]]) + (Jw[ry] @ Kw)[j:j + 1]
        D_out = (Jw[ry] @ ew)[j:j + 1]
    if np.any(np.abs(D_out) > 0):
        raise ValueError(f"the controller's response at {spec.break_at} has direct feedthrough from the break")
    return A, B, -C_out


def closed_loop_matrix(loop: SampledLoop) -> np.ndarray:
    """A - B C: the sampled closed loop (every loop closed, the break reconnected)."""
    return loop.A - loop.B @ loop.C


@dataclass(frozen=True)
class ClosedLoop:
    """The sampled closed loop of a controller at a trim, every loop closed: its poles (z plane).

    ``status`` is ``"ok"`` or why the linearization does not represent the loop (then ``poles`` is empty).
    """

    controller: str
    dt: float
    poles: np.ndarray
    status: str = "ok"
    notes: tuple = field(default_factory=tuple)

    def least_damped(self) -> tuple:
        """``(zeta, s)``: the smallest damping ratio -Re s / |s| over the poles that are not neutral
        (:func:`~hsv_casadi.control.loop_margins.neutral_poles`), and that pole, s = ln z / dt in 1/s; (1, 0) without one.
        Negative: a pole outside the unit disc.  Raises ValueError when the loop is not represented."""
        if self.status != "ok":
            raise ValueError(f"no poles: {self.status}")
        z = self.poles[~neutral_poles(self.poles, self.dt)]
        z = z[np.abs(z) > 0.0]  # a pole at the origin is dead-beat, damped at any rate
        if not z.size:
            return 1.0, 0j
        s = np.log(z.astype(complex)) / self.dt
        zeta = -s.real / np.abs(s)
        j = int(np.argmin(zeta))
        return float(zeta[j]), complex(s[j])


def closed_loop(controller: str, point, design=None, settings: ControllerSettings = ControllerSettings(),
                params: VehicleParams = VehicleParams(), aero: AeroCoefficients = AeroCoefficients(),
                kind_settings=None, parameters=None, estimates: str = "trim") -> ClosedLoop:
    """The sampled closed loop of ``controller`` at the trim ``point`` (arguments as :func:`sampled_loop`).

    The same rest state, step Jacobian and zero-order-hold plant as :func:`sampled_loop`, nothing broken:
    states [x; c], x+ = (Ad + Bd U_x) x + Bd U_c c, c+ = C_x x + C_c c.
    """
    ctrl = build(controller, point, design, settings, params, aero, kind_settings)
    rest = rest_linearization(ctrl, point, (), estimates)
    dt, nc = ctrl.settings.dt, rest.n_state
    if rest.status != "ok":
        return ClosedLoop(controller, dt, np.zeros(0, complex), rest.status, rest.notes)
    Ad, Bd = _sampled_plant(point, params, aero, parameters, dt)
    jac = rest.jacobian
    Jc, Jx = jac[:, :nc], jac[:, nc:nc + NX]
    rc, ru = slice(0, nc), slice(nc, nc + 3)
    A = np.block([[Ad + Bd @ Jx[ru], Bd @ Jc[ru]], [Jx[rc], Jc[rc]]])
    return ClosedLoop(controller, dt, np.linalg.eigvals(A), "ok", rest.notes)


def margins_table(controller: str, point, loops: tuple = tuple(LOOPS), **kwargs) -> list:
    """:func:`sampled_loop` for each loop name (one build, one rest linearization per cut set)."""
    return [sampled_loop(controller, point, name, **kwargs) for name in loops]


__all__ = ["BREAK_POINTS", "LOOPS", "NO_REST_STATE", "ClosedLoop", "LoopSpec", "SampledLoop", "broken_loop", "build", "closed_loop",
           "closed_loop_matrix",
           "cut_signal", "loop_spec", "loops_at", "margins_table", "rest_linearization", "sampled_loop"]
