"""An 800-s-capable copy of the hand-written NumPy reference: the same discrete laws on Python floats.

:class:`hsv_casadi.bench.numpy_reference.NumpyClosedLoop` is written from the paper's equations, not
from the CasADi graph, but it costs ~550 us per step on this machine (each NumPy call on a 1- to
7-element array costs about 1 us), i.e. ~7 min for one 800-s flight.  :class:`ScalarClosedLoop` runs
exactly its laws (it takes its constants: the ZOH matrices, P b, gains, bounds, the vehicle) on
Python floats with :mod:`math`, ~15x faster, and carries the run's metrics (max and RMS of
V - V_r and gamma - gamma_r over every step, the simulator's definitions) in the loop itself.
``tests/test_reference_flights.py`` checks it against the NumPy reference step by step and then
flies it for the whole 800-s runs.

:func:`rest_state` writes the controller's initial state out independently of
``Controller.initial_state`` (the reference-filter and kappa-filter steady states from the scenario's
V0, gamma0 and kappa0, predictors on the measurement, omega_hat from the analytic input sensitivity,
sigma_hat at rest); only the D(s) rest states are taken from the controller (checked: at rest, and
giving the trim command).
"""
from __future__ import annotations

import math
from operator import mul

import numpy as np

from hsv_casadi.bench.numpy_reference import NumpyClosedLoop
from hsv_casadi.core.model import NX


def _rows(A) -> tuple:
    return tuple(tuple(float(a) for a in row) for row in np.atleast_2d(A))


def _vec(v) -> tuple:
    return tuple(float(a) for a in np.ravel(v))


def _mv(rows, x):
    return [sum(map(mul, r, x)) for r in rows]


class ScalarClosedLoop:
    """The laws of :class:`NumpyClosedLoop` (same constants) on Python floats; ``fly`` gives the metrics."""

    def __init__(self, ctrl, substeps: int = 1):
        ref = NumpyClosedLoop(ctrl, substeps)
        self.numpy = ref
        self.P, self.A, self.dt, self.substeps = ref.params, ref.aero, ref.dt, ref.substeps
        assert ref.truncated_norm and ref.velocity_reference_is_error, "the paper's defaults only"
        self.term_index = ref.term_index
        L = ref.layout
        self.sl = {k: (s.start, s.stop) for k, s in L.items()}
        self.ref = {k: (_rows(Ad), _vec(Bd), _vec(C), _vec(CA), CB) for k, (Ad, Bd, C, CA, CB) in ref.ref.items()}
        Ad, Bd, C = ref.kappa
        self.kappa = (_rows(Ad), _vec(Bd), _vec(C))
        self.loops = {}
        for name, lm in ref.loops.items():
            sl = {k: (s.start, s.stop) for k, s in lm.slices.items()}
            self.loops[name] = dict(
                n=lm.n, Ad_p=_rows(lm.Ad_p), Bd_p=_vec(lm.Bd_p), Ad_D=_rows(lm.Ad_D), Bd_D=_vec(lm.Bd_D),
                C_D=_vec(lm.C_D), Pb=_vec(lm.Pb), k_g=lm.k_g, k=lm.feedback_gain, gain=lm.adaptation_gain,
                bounds={k: (float(v[0]), float(v[1])) for k, v in lm.bounds.items()}, eps=lm.epsilon,
                sl=sl, off=L[name].start)
        self.n_c = ctrl.n_state
        self._step = self._compile()

    # --- plant -----------------------------------------------------------------------------------
    def c_t(self, b):
        A = self.A
        return A.thrust_lean_slope * b if b < 1 else A.thrust_rich_offset + A.thrust_rich_slope * b

    # --- one period, as straight-line code -----------------------------------------------------------
    def _compile(self):
        """Write :meth:`step` out as one straight-line function: every matrix-vector product unrolled with the
        constants inlined (zero entries dropped), states as local variables.  Only the products are generated;
        the laws are the template below, line by line those of :class:`NumpyClosedLoop`."""
        nc = self.n_c
        c = [f"c{i}" for i in range(nc)]
        o = [f"o{i}" for i in range(nc)]
        lines = [f"def step(x, c, w):", "    V, h, alpha, gamma, q, b_, bd_ = x",
                 f"    {', '.join(c)}, = c", "    V_c, gamma_c, kappa_c = w[0], w[1], w[2]"]

        def dot(row, src):
            terms = [f"{a!r} * {v}" for a, v in zip(row, src) if a != 0.0]
            return " + ".join(terms) if terms else "0.0"

        def mv(dst, rows, src, bias, u):
            for d, row, b in zip(dst, rows, bias):
                lines.append(f"    {d} = {dot(row, src)}" + (f" + {b!r} * ({u})" if b != 0.0 else ""))

        ra = self.sl["ref"][0]
        for key, z0, cmd, y in (("V", ra, "V_c", "V_r"), ("gamma", ra + 3, "gamma_c", "gamma_r")):
            Ad, Bd, C, CA, CB = self.ref[key]
            lines.append(f"    {y} = {dot(C, c[z0:z0 + 3])}")
            mv(o[z0:z0 + 3], Ad, c[z0:z0 + 3], Bd, cmd)
        ka, kb = self.sl["kappa"]
        Ad, Bd, C = self.kappa
        lines.append(f"    kappa = min(max({dot(C, c[ka:kb])}, 0.0), 1.0)")
        mv(o[ka:kb], Ad, c[ka:kb], Bd, "kappa_c")
        L = self.loops

        def command(lm):
            a, b = lm["sl"]["z"]
            return f"-{lm['k']!r} * ({dot(lm['C_D'], c[lm['off'] + a:lm['off'] + b])})"

        lines += [f"    beta_c = min(max({command(L['velocity'])}, P.throttle_min), P.throttle_max)",
                  f"    theta_c = {command(L['flight_path'])}",
                  f"    dM_c = {command(L['pitch'])}",
                  "    dM, kappa_f, allocated, u = allocation(V, h, beta_c, dM_c, kappa)"]
        for name, xm, r, u in (("velocity", ["(V - V_r)"], "0.0", "beta_c"), ("flight_path", ["gamma"], "gamma_r", "theta_c"),
                               ("pitch", ["(alpha + gamma)", "q"], "theta_c", "(allocated / P.pitch_inertia)")):
            lm = L[name]
            off, sl = lm["off"], lm["sl"]
            xa, xb = sl["x_hat"]
            x_hat = c[off + xa:off + xb]
            za, zb = sl["z"]
            at = {k: off + sl[k][0] for k in ("omega", "chi", "sigma", "norm")}
            pre = name[0]
            for i, e in enumerate(xm):
                lines.append(f"    {pre}_xm{i} = {e}")
            absx = [f"abs({pre}_xm{i})" for i in range(len(xm))]
            lines.append(f"    {pre}_norm = max({c[at['norm']]}, {', '.join(absx)})")
            lines.append(f"    {pre}_y = -(" + " + ".join(f"({xh} - {pre}_xm{i}) * {pb!r}" for i, (xh, pb) in
                                                 enumerate(zip(x_hat, lm['Pb']))) + ")")
            for est, reg in (("omega", f"{pre}_y * {u}"), ("chi", f"{pre}_y * {pre}_norm"), ("sigma", f"{pre}_y")):
                lo, hi = lm["bounds"][est]
                eps, th, t = lm["eps"], c[at[est]], o[at[est]]
                # NumpyClosedLoop.adapt written out: projection (scales an outward update in the boundary layer), Euler step, clip
                lines += [f"    yy = {reg}",
                          f"    zz = ({th} - {0.5 * hi + 0.5 * lo!r}) / {0.5 * hi - 0.5 * lo!r}",
                          f"    ff = ({1.0 + eps!r} * zz * zz - 1.0) / {eps!r}",
                          "    if ff > 0 and yy * zz > 0:", "        yy = yy * (1.0 - ff)",
                          f"    {t} = {th} + {self.dt!r} * ({lm['gain']!r} * yy)",
                          f"    {t} = {lo!r} if {t} < {lo!r} else ({hi!r} if {t} > {hi!r} else {t})"]
            lines.append(f"    {pre}_eta = {o[at['omega']]} * {u} + {o[at['chi']]} * {pre}_norm + {o[at['sigma']]}")
            mv(o[off + xa:off + xb], lm["Ad_p"], x_hat, lm["Bd_p"], f"{pre}_eta")
            mv(o[off + za:off + zb], lm["Ad_D"], c[off + za:off + zb], lm["Bd_D"], f"{pre}_eta - {lm['k_g']!r} * {r}")
            lines.append(f"    {o[at['norm']]} = {pre}_norm")
        if "alloc_prev" in self.sl:
            a, _ = self.sl["alloc_prev"]
            lines += [f"    {o[a]} = u[1]", f"    {o[a + 1]} = u[2]"]
        lines.append(f"    return rk4(x, u, w), [{', '.join(o)}], V - V_r, gamma - gamma_r")
        scope = {"P": self.P, "allocation": self._allocation, "rk4": self._rk4_source(),
                 "abs": abs, "max": max, "min": min}
        exec(compile("\n".join(lines), "<scalar reference step>", "exec"), scope)
        self.source = "\n".join(lines)
        return scope["step"]

    def _allocation(self, V, h, beta_c, dM_c, kappa):
        """Throttle thrust, moment (34) and the clipped closed form (35) on the nominal model."""
        P = self.P
        qbar = 0.5 * (P.sea_level_density * math.exp(-h / P.density_scale_height)) * V * V
        thrust = qbar * P.reference_area * self.c_t(beta_c)
        dM = P.pitch_inertia * dM_c
        auth = thrust * P.nozzle_arm
        s_phi = kappa * dM / auth if auth > 1e-6 else 0.0
        phi = min(max(math.asin(min(max(s_phi, -1.0), 1.0)), -P.nozzle_limit), P.nozzle_limit)
        eff = qbar * P.reference_area * P.mean_chord * P.elevator_coefficient
        de = (1 - kappa) * dM / eff if eff > 1e-6 else 0.0
        de = min(max(de, -P.elevator_limit), P.elevator_limit)
        return dM, kappa, eff * de + thrust * P.nozzle_arm * math.sin(phi), (beta_c, de, phi)

    def _rk4_source(self):
        """Classical RK4 over one period (``substeps`` steps, input and multipliers held) of eqs. (1)-(5) with the
        Table 1 multipliers, the expressions of ``NumpyClosedLoop.dynamics`` with the vehicle's constants written in
        as literals (``tests/test_reference_flights.py`` checks the whole step against ``NumpyClosedLoop``)."""
        P, A = self.P, self.A
        k = {n: repr(float(getattr(P, n))) for n in (
            "sea_level_density", "density_scale_height", "reference_area", "earth_radius", "elevator_coefficient",
            "mean_chord", "nozzle_arm", "gravitational_parameter", "mass", "pitch_inertia", "engine_natural_frequency",
            "engine_damping")}
        k.update({n: repr(float(getattr(A, n))) for n in (
            "lift_alpha", "drag_alpha2", "drag_alpha", "drag_zero", "thrust_lean_slope", "thrust_rich_offset",
            "thrust_rich_slope", "moment_alpha2", "moment_alpha", "moment_zero", "pitch_damping_alpha2",
            "pitch_damping_alpha", "pitch_damping_zero")})
        body = """
def f(V, h, a, g, q, b, bd):
    qS = 0.5 * {sea_level_density} * exp(-h / {density_scale_height}) * V * V * {reference_area}
    r = h + {earth_radius}
    lift = qS * e_CL * {lift_alpha} * a
    drag = qS * e_CD * ({drag_alpha2} * a * a + {drag_alpha} * a + {drag_zero})
    thrust = qS * e_CT * ({thrust_lean_slope} * b if b < 1 else {thrust_rich_offset} + {thrust_rich_slope} * b)
    CMa = e_CMa * ({moment_alpha2} * a * a + {moment_alpha} * a + {moment_zero})
    CMq = e_CMq * q * {mean_chord} / (2 * V) * ({pitch_damping_alpha2} * a * a + {pitch_damping_alpha} * a
                                               + {pitch_damping_zero})
    moment = qS * {mean_chord} * (CMa - c_e * a + CMq) + qS * {mean_chord} * c_e * de + thrust * {nozzle_arm} * sin_phi
    m = e_m * {mass}
    Vd = (thrust * cos(a + phi) - drag) / m - {gravitational_parameter} * sin(g) / (r * r)
    gd = (lift + thrust * sin(a + phi)) / (m * V) - ({gravitational_parameter} - V * V * r) * cos(g) / (V * r * r)
    return (Vd, V * sin(g), q - gd, gd, moment / {pitch_inertia}, bd,
            -2 * {engine_damping} * {engine_natural_frequency} * bd - {engine_natural_frequency} * {engine_natural_frequency} * b
            + {engine_natural_frequency} * {engine_natural_frequency} * bc)
"""
        src = ["def rk4(x, u, w):", "    bc, de, phi = u", "    sin_phi = sin(phi)", "    p = w[3:]",
               "    " + ", ".join(f"e_{t}" for t in ("CL", "CD", "CMa", "CMq", "ce", "CT", "m")) + " = "
               + ", ".join("1.0" if i is None else f"p[{i}]" for i in self.term_index),
               f"    c_e = e_ce * {k['elevator_coefficient']}"]
        src += ["    " + line for line in body.format(**k).strip().splitlines()]
        H = self.dt / self.substeps
        src += ["    x0, x1, x2, x3, x4, x5, x6 = x", f"    for _ in range({self.substeps}):",
                "        a0, a1, a2, a3, a4, a5, a6 = f(x0, x1, x2, x3, x4, x5, x6)"]
        for i, (prev, cur, frac) in enumerate((("a", "b", H / 2), ("b", "c", H / 2), ("c", "d", H))):
            args = ", ".join(f"x{j} + {frac!r} * {prev}{j}" for j in range(7))
            src.append(f"        {cur}0, {cur}1, {cur}2, {cur}3, {cur}4, {cur}5, {cur}6 = f({args})")
        for j in range(7):
            src.append(f"        x{j} = x{j} + {H / 6!r} * (a{j} + 2 * b{j} + 2 * c{j} + d{j})")
        src.append("    return [x0, x1, x2, x3, x4, x5, x6]")
        scope = {"exp": math.exp, "sin": math.sin, "cos": math.cos}
        exec(compile("\n".join(src), "<scalar reference plant>", "exec"), scope)
        self.plant_source = "\n".join(src)
        return scope["rk4"]

    def step(self, x, c, w):
        """``(x_next, c_next, V_err, gamma_err)``: the errors are those of the step's start (x against V_r, gamma_r)."""
        return self._step(x, c, w)

    def fly(self, X0, W, keep_every: int = 0):
        """Fly ``W`` (one row per period) from ``X0``; metrics as ``sims.scenarios.run_metrics`` names them.

        ``keep_every > 0`` also returns the full state at every ``keep_every``-th step's start.
        """
        x, c = [float(v) for v in X0[:NX]], [float(v) for v in X0[NX:]]
        rows = np.asarray(W, float).tolist()
        max_V = max_g = sV = sg = 0.0
        t_V = t_g = 0
        kept = []
        for k, w in enumerate(rows):
            if keep_every and k % keep_every == 0:
                kept.append(x + c)
            x, c, eV, eg = self.step(x, c, w)
            aV, ag = abs(eV), abs(eg)
            if aV > max_V:
                max_V, t_V = aV, k
            if ag > max_g:
                max_g, t_g = ag, k
            sV += eV * eV
            sg += eg * eg
        n = len(rows)
        return {"max_abs_V_error_mps": max_V, "t_max_V_s": t_V * self.dt,
                "max_abs_gamma_error_deg": math.degrees(max_g), "t_max_gamma_s": t_g * self.dt,
                "rms_V_error_mps": math.sqrt(sV / n), "rms_gamma_error_deg": math.degrees(math.sqrt(sg / n)),
                "samples": n, "final_state": np.array(x + c), "kept": np.array(kept)}


def rest_state(ctrl, point, V0: float, gamma0: float, kappa0: float) -> np.ndarray:
    """``[x; c]`` at rest on ``point``, written out without ``Controller.initial_state`` (see the module doc).

    Reference filters [V0, V0, 0], [gamma0, gamma0, 0] (unit-DC-gain cascades at rest on the commands);
    kappa filter [kappa0, kappa0, 0]; predictors on the measurement, chi_hat = 0, the norm state at
    max |x_m|; omega_hat at the nominal input sensitivity over b (dV_dot/dbeta for the velocity loop,
    dgamma_dot/dalpha for the flight path, 1 for pitch) and sigma_hat so that A_m x_m + b eta_hat = 0
    with eta_hat = omega_hat u_trim + sigma_hat; the D(s) rest states (an SVD null vector) from the controller.
    """
    S, P, A = ctrl.settings, ctrl.params, ctrl.aero
    x, u = np.asarray(point.x, float), np.asarray(point.u, float)
    V, h, alpha, gamma, q, beta = x[:6]
    bc, de, phi = u
    c_ctrl = ctrl.initial_state(x, u, kappa0, V0, gamma0)
    c = np.full(ctrl.n_state, np.nan)
    L = ctrl.layout
    c[L["ref"]] = [V0, V0, 0.0, gamma0, gamma0, 0.0]
    c[L["kappa"]] = [kappa0, kappa0, 0.0]
    qS = 0.5 * P.sea_level_density * math.exp(-h / P.density_scale_height) * V * V * P.reference_area
    m = P.mass
    slope = A.thrust_lean_slope if beta < 1 else A.thrust_rich_slope  # dC_T/dbeta at the plant's beta
    dVd_dbeta = qS * slope * math.cos(alpha + phi) / m
    thrust_c = qS * (A.thrust_lean_slope * bc if bc < 1 else A.thrust_rich_offset + A.thrust_rich_slope * bc)
    thrust = qS * (A.thrust_lean_slope * beta if beta < 1 else A.thrust_rich_offset + A.thrust_rich_slope * beta)
    dgd_dalpha = (qS * A.lift_alpha + thrust * math.cos(alpha + phi)) / (m * V)
    moment = qS * P.mean_chord * P.elevator_coefficient * de + thrust_c * P.nozzle_arm * math.sin(phi)
    loops = {"velocity": (S.velocity, np.array([V - V0]), bc, dVd_dbeta / S.velocity.b[0]),
             "flight_path": (S.flight_path, np.array([gamma]), alpha + gamma, dgd_dalpha / S.flight_path.b[0]),
             "pitch": (S.pitch, np.array([alpha + gamma, q]), moment / P.pitch_inertia, 1.0)}
    for name, (design, xm, u_trim, omega) in loops.items():
        Am, b, _ = design.matrices()
        eta = float(-(np.asarray(Am)[-1] @ xm) / np.asarray(b)[-1, 0])
        vals = {"x_hat": xm, "omega": omega, "chi": 0.0, "sigma": eta - omega * u_trim,
                "norm": np.max(np.abs(xm))}
        for key, v in vals.items():
            c[L[f"{name}.{key}"]] = v
        zs = L[f"{name}.z"]
        z = c_ctrl[zs]
        A_D, _, C_D = ctrl.loops[name].D_realization
        assert np.max(np.abs(A_D @ z)) <= 1e-12 * max(1.0, np.max(np.abs(A_D)) * np.max(np.abs(z)))  # at rest
        u_out = float(-design.feedback_gain * (C_D @ z).item())
        assert abs(u_out - u_trim) <= 1e-12 * max(1.0, abs(u_trim))  # gives the trim command
        c[zs] = z
    if "alloc_prev" in L:
        c[L["alloc_prev"]] = u[1:3]
    assert not np.isnan(c).any()
    return np.concatenate([x, c])


def reference_setup(scenario, options, run: int = 0, duration: float | None = None):
    """``(ctrl, X0, W)`` of run ``run`` of ``scenario`` under ``options``: the simulator's trim, controller and
    exogenous inputs (``sims.scenarios``), the initial state from :func:`rest_state`, one row of ``W`` per period."""
    from sims.scenarios import controller_for, run_inputs, uncertainty_realization
    from trim import trim

    assert options.start == "nominal-trim" and options.controller_kind == "l1"
    duration = scenario.duration if duration is None else duration
    dt = options.controller.dt
    n = int(round(duration / dt))
    t_u, p_u = uncertainty_realization(scenario.duration, options)
    ref, schedule = scenario.reference, scenario.runs[run]
    point = trim(ref.V0, scenario.altitude, ref.gamma0, schedule.initial, params=options.params, aero=options.aero)
    ctrl = controller_for(point, options)
    X0 = rest_state(ctrl, point, ref.V0, ref.gamma0, schedule.initial)
    W = run_inputs(scenario, schedule, dt, t_u, p_u).evaluate(0, n).T
    return ctrl, X0, W


def fly_case(scenario, options, run: int = 0, keep_every: int = 1000, duration: float | None = None) -> dict:
    """The reference's flight of one run (see :func:`reference_setup`); top-level so that a process pool can call it."""
    ctrl, X0, W = reference_setup(scenario, options, run, duration)
    return ScalarClosedLoop(ctrl, options.substeps).fly(X0, W, keep_every)


def fly_in_subprocesses(jobs: dict, folder, parallel: int = 2) -> dict:
    """``{name: fly_case(*args)}`` for ``jobs = {name: args}``, ``parallel`` fresh Python processes at a time.

    Plain subprocesses (``python -m tests.scalar_reference IN OUT``, pickles in ``folder``) rather than a process
    pool: nothing of the parent (threads, pytest's capture) is inherited.
    """
    import pickle
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    folder = Path(folder)
    pending, running, done = list(jobs.items()), [], {}
    for i, (name, args) in enumerate(pending):
        (folder / f"in{i}.pkl").write_bytes(pickle.dumps(args))
    queue = [(i, name) for i, (name, _) in enumerate(pending)]
    while queue or running:
        while queue and len(running) < parallel:
            i, name = queue.pop(0)
            proc = subprocess.Popen([sys.executable, "-m", "tests.scalar_reference", str(folder / f"in{i}.pkl"),
                                     str(folder / f"out{i}.pkl")], cwd=root, stderr=subprocess.PIPE)
            running.append((i, name, proc))
        i, name, proc = running.pop(0)
        err = proc.communicate()[1]
        if proc.returncode != 0:
            raise RuntimeError(f"reference flight {name!r} failed:\n{err.decode(errors='replace')[-3000:]}")
        done[name] = pickle.loads((folder / f"out{i}.pkl").read_bytes())
    return done


if __name__ == "__main__":
    import pickle
    import sys

    args = pickle.loads(open(sys.argv[1], "rb").read())
    with open(sys.argv[2], "wb") as f:
        pickle.dump(fly_case(*args), f)
