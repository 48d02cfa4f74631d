"""The paper's Section 4 simulation studies: scenario definitions, runs, metrics and result files.

* ``paper-case1`` (Section 4.2): four constant allocation settings kappa = 0, 0.3, 0.6, 1 (the
  paper plots four settings without listing them; this choice spans elevator-only to
  nozzle-only).
* ``paper-case2`` (Section 4.3): kappa = 0.2, stepping by +0.6 at 280 s and -0.3 at 550 s.

Both start from the nominal trim at V = 4590.28 m/s, h = 33528 m and track the Section 4.1
steps (V +500 m/s at 100 s; gamma +0.8 deg at 100 s, -1.1 deg at 350 s, +0.3 deg at 600 s)
under time-varying Table 1 uncertainty (one seeded realization shared by all runs of a
scenario), or with all multipliers at 1 (``nominal``).
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Optional

import numpy as np

from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.input_delay import delay_periods, delayed
from hsv_casadi.control.references import command_steps, time_grid
from hsv_casadi.core.output_folder import make_folder, new_file, write_file
from hsv_casadi.core.options import BACKENDS, STARTS, BackendKind, ControllerKind, StartKind, check_choice, check_controller
from hsv_casadi.core.registry import controller_entry
from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.progress import text_progress
from hsv_casadi.core.validation import SUBSTEPS_RANGE, check_log_interval, check_sampling
from trim import memoized_trim, trim

from .closed_loop import RunResult, run_closed_loop
from .step_metrics import reference_step_metrics
from .scenario_files import SCENARIOS, KappaSchedule, Scenario  # noqa: F401 - the scenario types, re-exported
from .exogenous import RunInputs
from .uncertainty import UncertaintySettings, corners, sample_uncertainty, sample_uncertainty_batch

@dataclass(frozen=True)
class SimulationOptions:
    """How to run a scenario."""

    seed: int = 1
    nominal: bool = False
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    substeps: int = 1
    log_interval: float = 0.05  # s between recorded samples (statistics use every step)
    chunk: int = 5000
    backend: BackendKind = "compiled"  # generated C; "vm" runs the same Functions in CasADi's virtual machine
    controller_kind: ControllerKind = "l1"  # a name in the controller registry (hsv_casadi/core/registry.py)
    uncertainty_corner: Optional[int] = None  # 0..31: constant Table 1 corner instead of the random process
    # "nominal-trim" (default: the paper's initial condition, today's results) or "uncertain-trim": the
    # uncertain plant starts trimmed at its t = 0 multipliers (docs/FIDELITY.md)
    start: StartKind = "nominal-trim"  # "uncertain-trim": the uncertain plant starts from its own trim
    # the controller's own settings (its registry entry's settings class, e.g. ScheduleSettings for
    # l1-scheduled); None: that class's defaults
    kind_settings: Optional[Any] = None

    def __post_init__(self) -> None:
        check_choice("backend", self.backend, BACKENDS)
        check_controller("controller_kind", self.controller_kind)
        if self.kind_settings is not None:
            expected = controller_entry(self.controller_kind).settings_class()
            if expected is None or not isinstance(self.kind_settings, expected):
                raise InputRangeError(f"kind_settings of controller {self.controller_kind!r} must be "
                                      f"{'None (it has no settings of its own)' if expected is None else expected.__name__}"
                                      f", got {type(self.kind_settings).__name__}")
        check_choice("start", self.start, STARTS)
        lo, hi = SUBSTEPS_RANGE
        if not (isinstance(self.substeps, int) and lo <= self.substeps <= hi):
            raise InputRangeError(f"substeps must be an integer in [{lo}, {hi}], got {self.substeps!r}")
        if not (isinstance(self.chunk, int) and self.chunk >= 1):
            raise InputRangeError(f"chunk must be an integer >= 1, got {self.chunk!r}")
        check_log_interval(self.controller.dt, self.log_interval)  # a history at the interval it states
        n_corners = 2 ** len(self.uncertainty.parameters)  # the corners of the run's parameter set
        if self.uncertainty_corner is not None and not (isinstance(self.uncertainty_corner, int)
                                                        and 0 <= self.uncertainty_corner < n_corners):
            raise InputRangeError(f"uncertainty_corner must be an integer in [0, {n_corners - 1}], "
                                  f"got {self.uncertainty_corner!r}")
        if self.nominal and self.uncertainty_corner is not None:  # the record would name a corner that did not run
            raise InputRangeError(f"nominal and uncertainty_corner = {self.uncertainty_corner} are mutually exclusive")
    uncertainty: UncertaintySettings = field(default_factory=UncertaintySettings)
    uncertainty_interval: float = 0.1  # s; the realization is sampled on this grid and interpolated,
    # so it is the same continuous process whatever the controller step
    params: VehicleParams = field(default_factory=VehicleParams)
    aero: AeroCoefficients = field(default_factory=AeroCoefficients)

    @property
    def allocator(self) -> str:
        """The allocator in use; it is a controller setting (``controller.allocator``), held there only."""
        return self.controller.allocator


@dataclass(frozen=True)
class ScenarioResult:
    """Runs of one scenario with their metrics, and the uncertainty realization they shared."""

    scenario: Scenario
    options: SimulationOptions
    schedules: list
    runs: list  # RunResult
    metrics: list  # dict per run
    uncertainty_t: np.ndarray
    uncertainty: np.ndarray
    def to_json(self) -> dict:
        return {"scenario": self.scenario.name, "description": self.scenario.description,
                "backend": self.options.backend, "seed": None if self.options.nominal else self.options.seed,
                "nominal": self.options.nominal, "uncertainty_corner": self.options.uncertainty_corner,
                "allocator": self.options.allocator, "controller": self.options.controller_kind, "duration_s": self.scenario.duration,
                "controller_dt_s": self.options.controller.dt, "substeps": self.options.substeps,
                "norm": self.options.controller.norm,
                "velocity_reference": self.options.controller.velocity_reference,
                "uncertainty_correlation_time_s": self.options.uncertainty.correlation_time,
                **({"start": self.options.start} if self.options.start != "nominal-trim" else {}),
                "runs": self.metrics}


def controller_for(point, options: SimulationOptions):
    """The controller a run uses, built by its registry entry (:mod:`hsv_casadi.core.registry`).

    Parameters
    ----------
    point : trim.TrimPoint
        The run's initial trim (a controller designed at a trim, like the baseline, uses it).
    options : SimulationOptions
        ``controller_kind``, controller settings, the kind's own settings and vehicle.
    """
    # The entry's module is imported only when a run uses it (start-up time).
    build = controller_entry(options.controller_kind).build_function()
    return build(options.controller, options.params, options.aero, point=point, kind_settings=options.kind_settings)


#: Realizations computed ahead for a batch of runs (:func:`prefetch_uncertainty`), until :func:`clear_prefetched`.
_PREFETCHED: dict = {}


def prefetch_uncertainty(duration: float, options_list) -> None:
    """Sample the random realizations of many runs at once (one recursion for all) for :func:`uncertainty_realization`.

    A run with the same duration, seed and uncertainty settings then takes its realization from
    here instead of sampling it alone (bit for bit the same values); the batch ends with
    :func:`clear_prefetched`.

    Parameters
    ----------
    duration : float
        Simulated time of the runs, s.
    options_list : sequence of SimulationOptions
        The runs; those sharing uncertainty settings and sample interval are sampled together.
    """
    groups: dict = {}
    for o in options_list:
        groups.setdefault((o.uncertainty_interval, o.uncertainty), []).append(o)
    for (interval, settings), group in groups.items():
        seeds = list(dict.fromkeys(o.seed for o in group))  # corner runs share one seed
        t, values = sample_uncertainty_batch(duration + interval, interval, seeds, settings)
        for seed, v in zip(seeds, values):
            _PREFETCHED[(duration, seed, interval, settings)] = (t, v)


def clear_prefetched() -> None:
    """Drop the realizations :func:`prefetch_uncertainty` computed and no run took."""
    _PREFETCHED.clear()


def uncertainty_realization(duration: float, options: SimulationOptions):
    """(t, values[n, 5]) of the Table 1 multipliers for a run (all ones if ``options.nominal``)."""
    constant = options.nominal or options.uncertainty_corner is not None
    if constant and options.seed is not None:  # the random draws would be discarded: only the grid is needed
        t = time_grid(duration + options.uncertainty_interval, options.uncertainty_interval)
        values = np.empty((len(t), len(options.uncertainty.parameters)))
    else:
        ready = _PREFETCHED.get((duration, options.seed, options.uncertainty_interval, options.uncertainty), None)
        t, values = ready if ready is not None else sample_uncertainty(
            duration + options.uncertainty_interval, options.uncertainty_interval, options.seed, options.uncertainty)
    if options.nominal:
        values = np.ones_like(values)
    elif options.uncertainty_corner is not None:
        values = np.tile(corners(options.uncertainty)[options.uncertainty_corner], (len(t), 1))
    return t, values


def simulate_scenario(scenario: Scenario, options: SimulationOptions = SimulationOptions(),
                      progress: bool = True, input_delay: float = 0.0) -> ScenarioResult:
    """Run every kappa schedule of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        E.g. ``SCENARIOS["paper-case2"]``.
    options : SimulationOptions
        Seed, nominal flag, controller settings, integration and logging.
    progress : bool
        Show a progress bar on stderr.
    input_delay : float
        A pure delay on the actuator commands, s, in whole controller periods
        (:mod:`hsv_casadi.control.input_delay`); 0 (default) runs the controller itself.
    """
    dt = options.controller.dt
    periods = delay_periods(input_delay, dt) if input_delay else 0
    if scenario.duration < dt * (1 - 1e-9):
        raise InputRangeError(f"duration = {scenario.duration:g} s is shorter than one controller period "
                              f"({dt:g} s); valid range [{dt:g}, 1e5] s")
    n_steps, log_every = check_sampling(scenario.duration, dt, options.log_interval)
    t_u, p_u = uncertainty_realization(scenario.duration, options)
    ref = scenario.reference
    runs, metrics = [], []
    # uncertain-trim: the plant is trimmed at its own t = 0 multipliers (a cruising vehicle is trimmed).
    p_start = p_u[0] if options.start == "uncertain-trim" else None
    for i, schedule in enumerate(scenario.runs):
        point = (memoized_trim(ref.V0, scenario.altitude, ref.gamma0, schedule.initial, params=options.params,
                               aero=options.aero) if p_start is None else
                 trim(ref.V0, scenario.altitude, ref.gamma0, schedule.initial, uncertainty=p_start,
                      params=options.params, aero=options.aero, parameters=options.uncertainty.parameters))
        ctrl = controller_for(point, options)
        if periods:
            ctrl = delayed(ctrl, periods)
        X0 = np.concatenate([point.x, ctrl.initial_state(point.x, point.u, schedule.initial, ref.V0, ref.gamma0)])

        exogenous = run_inputs(scenario, schedule, dt, t_u, p_u)

        label = f"{scenario.name} run {i + 1}/{len(scenario.runs)} ({schedule.label})"
        result = run_closed_loop(ctrl, X0, exogenous, n_steps, chunk=options.chunk,
                                 log_every=log_every,
                                 substeps=options.substeps, backend=options.backend, on_divergence="stop",
                                 progress=text_progress(label) if progress else None,
                                 parameters=options.uncertainty.parameters)
        runs.append(result)
        metrics.append(run_metrics(result, schedule, scenario, options))
    return ScenarioResult(scenario, options, list(scenario.runs), runs, metrics, t_u, p_u)


def run_inputs(scenario: Scenario, schedule: KappaSchedule, dt: float, t_u: np.ndarray, p_u: np.ndarray) -> RunInputs:
    """The exogenous inputs of one run: the scenario's commands, the kappa ``schedule`` and the multipliers
    ``p_u`` sampled on ``t_u`` (as :func:`uncertainty_realization` returns them), at controller period ``dt``."""
    ref = scenario.reference
    return RunInputs(dt, partial(command_steps, scenario=ref), ref.V_step_times, ref.gamma_step_times,
                     schedule.value, schedule.step_times, t_u, p_u,
                     constant=bool(np.all(p_u == p_u[0])))  # nominal and corner runs


def run_metrics(run: RunResult, schedule: KappaSchedule, scenario: Scenario, options: SimulationOptions) -> dict:
    """The numbers quoted for one run (SI, except the ``_deg`` keys).

    Parameters
    ----------
    run : RunResult
        The closed-loop run (possibly stopped early: ``status`` is then ``"diverged"``).
    schedule : KappaSchedule
        Its allocation schedule.
    scenario : Scenario
        Supplies the step sizes the percentages refer to.
    options : SimulationOptions
        Supplies the controller period.
    """
    s = run.stats
    ref = scenario.reference
    # A study without steps in a channel has no step to refer to: its percentage is NaN.
    largest_gamma_step = max((abs(x) for x in ref.gamma_step_sizes), default=0.0)
    largest_V_step = max((abs(x) for x in ref.V_step_sizes), default=0.0)
    deg = math.degrees
    return {
        "kappa": schedule.initial if not schedule.step_times else {
            "initial": schedule.initial, "step_times_s": list(schedule.step_times),
            "step_sizes": list(schedule.step_sizes)},
        "label": schedule.label,
        "status": "diverged" if run.diverged else "ok",
        "diverged": run.diverged,
        "max_abs_V_error_mps": s.max_V_err, "t_max_abs_V_error_s": s.t_max_V_err,
        "max_abs_gamma_error_deg": deg(s.max_gamma_err), "t_max_abs_gamma_error_s": s.t_max_gamma_err,
        "gamma_error_pct_of_step": _percent(s.max_gamma_err, largest_gamma_step),
        "V_error_pct_of_step": _percent(s.max_V_err, largest_V_step),
        "rms_V_error_mps": math.sqrt(s.sum_V_err2 / max(s.n, 1)),
        "rms_gamma_error_deg": deg(math.sqrt(s.sum_gamma_err2 / max(s.n, 1))),
        "beta_c_min": run.minima["beta_c"], "beta_c_max": run.maxima["beta_c"],
        "delta_e_min_deg": deg(run.minima["delta_e"]), "delta_e_max_deg": deg(run.maxima["delta_e"]),
        "phi_min_deg": deg(run.minima["phi"]), "phi_max_deg": deg(run.maxima["phi"]),
        "max_abs_moment_error_Nm": s.max_moment_err,
        "rms_moment_error_Nm": math.sqrt(s.sum_moment_err2 / max(s.n, 1)),
        "max_abs_moment_demand_Nm": s.max_moment_demand,
        "saturated_throttle_samples": run.saturation_counts["sat_throttle"],
        "saturated_elevator_samples": run.saturation_counts["sat_elevator"],
        "saturated_nozzle_samples": run.saturation_counts["sat_nozzle"],
        "saturated_elevator_time_s": run.saturation_counts["sat_elevator"] * options.controller.dt,
        "saturated_nozzle_time_s": run.saturation_counts["sat_nozzle"] * options.controller.dt,
        "allocator": options.allocator,
        **paper_readings(run, scenario),
        "samples": run.steps, "wall_time_s": run.wall_time_s,
        "reference_steps": reference_step_metrics(run.history, ref, scenario.duration),
    }


def _percent(value: float, of: float) -> float:
    """100 value / of, NaN when there is nothing to refer to (no step in that channel)."""
    return 100.0 * value / of if of > 0 else math.nan


AFTER_TRANSIENT_WINDOW = 100.0  # s, "after transients": the last 100 s of each constant-command segment


def paper_readings(run: RunResult, scenario: Scenario) -> dict:
    """The other readings of the paper's "within 3.5 % of the magnitude of the reference" (docs/FIDELITY.md).

    From the recorded (``log_interval``, 20 Hz) histories: the peak error over the peak |gamma_r|; the
    RMS error over the RMS of gamma_r; and the peak error in the last 100 s of each segment between
    gamma command steps (and the end of the run), over the largest step.  The peak-over-largest-step
    reading stays ``gamma_error_pct_of_step`` (every controller step).

    Parameters
    ----------
    run : RunResult
        The closed-loop run (NaN samples after a divergence are left out).
    scenario : Scenario
        Supplies the gamma steps and the duration.
    """
    t, err, gr = (np.asarray(run.history[k], float) for k in ("t", "gamma_error", "gamma_r"))
    ok = np.isfinite(err)
    t, err, gr = t[ok], err[ok], gr[ok]
    ref = scenario.reference
    largest = max((abs(x) for x in ref.gamma_step_sizes), default=0.0)
    peak_ref = float(np.max(np.abs(gr))) if gr.size else math.nan
    rms_ref = float(np.sqrt(np.mean(gr**2))) if gr.size else math.nan
    edges = [0.0] + [x for x in ref.gamma_step_times if 0 < x < scenario.duration] + [scenario.duration]
    after = [np.abs(err[(t >= max(a, b - AFTER_TRANSIENT_WINDOW)) & (t <= b)]) for a, b in zip(edges, edges[1:])]
    after_max = max((float(a.max()) for a in after if a.size), default=math.nan)
    max_err = float(np.max(np.abs(err))) if err.size else math.nan
    rms_err = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
    return {
        "gamma_error_pct_of_peak_reference": 100.0 * max_err / peak_ref if peak_ref > 0 else math.nan,
        "gamma_error_rms_pct_of_reference_rms": 100.0 * rms_err / rms_ref if rms_ref > 0 else math.nan,
        "after_transients_max_abs_gamma_error_deg": math.degrees(after_max),
        "after_transients_gamma_error_pct_of_step": _percent(after_max, largest),
    }


def save_results(result: ScenarioResult, out_dir, study_text: Optional[str] = None) -> dict:
    """Write ``metrics.json``, ``histories.npz``, ``uncertainty.csv`` (and ``study.toml``); return the paths.

    Parameters
    ----------
    result : ScenarioResult
        Output of :func:`simulate_scenario`.
    out_dir : path
        Output folder (created): the command passes its staging folder
        (:func:`hsv_casadi.core.output_folder.open_output`); each file is replaced atomically, never through a link.
    study_text : str, optional
        The complete study file of the run (:meth:`sims.study.Study.to_toml`): written as ``study.toml``,
        its SHA-256 recorded in ``metrics.json`` as ``study_sha256`` (provenance: ``hsv simulate --study
        OUT/study.toml`` flies the same run again).
    """
    out = Path(out_dir)
    make_folder(out)
    paths = {"metrics": out / "metrics.json", "histories": out / "histories.npz", "uncertainty": out / "uncertainty.csv"}
    document = result.to_json()
    if study_text is not None:
        paths["study"] = out / "study.toml"
        write_file(paths["study"], study_text)
        document = {**document, "study_sha256": hashlib.sha256(study_text.encode()).hexdigest()}
    write_file(paths["metrics"], json.dumps(document, indent=2))
    arrays = {}
    for i, run in enumerate(result.runs):
        for k, v in run.history.items():
            arrays[f"run{i}/{k}"] = v
    arrays["labels"] = np.array([s.label for s in result.schedules])
    # Uncompressed: the float histories deflate by a third only, and compressing took longer than the flight.
    with new_file(paths["histories"]) as f:
        np.savez(f, **arrays)
    table = np.column_stack([result.uncertainty_t, result.uncertainty])
    names = result.options.uncertainty.parameters
    write_file(paths["uncertainty"], "\n".join(["t_s," + ",".join(names), *csv_rows(table)]) + "\n")
    return paths


def csv_rows(table: np.ndarray, fmt: str = "%.10g") -> list:
    """The rows ``np.savetxt(f, table, fmt=fmt, delimiter=",")`` writes, byte for byte, formatted faster.

    A constant column (every multiplier of a nominal or corner run) is formatted once; the others
    value by value with the same ``%`` formatting (half of savetxt's time, one pass).

    Parameters
    ----------
    table : ndarray (n, m)
        The values.
    fmt : str
        One ``%`` format for every value.
    """
    columns = []
    for col in np.asarray(table, dtype=np.float64).T:
        bits = col.view(np.uint64)
        if col.size and (bits == bits[0]).all():  # the very same double throughout (so -0.0 and NaN too)
            columns.append([fmt % float(col[0])] * col.size)
        else:
            columns.append(list(map(fmt.__mod__, col.tolist())))
    return list(map(",".join, zip(*columns)))
