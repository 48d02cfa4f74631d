"""Monte Carlo robustness campaign over the Table 1 uncertainty (``hsv montecarlo``).

A campaign (:class:`CampaignSpec`) is a list of independent closed-loop runs of one scenario:

* ``runs`` random realizations of the time-varying Table 1 process, realization ``i`` with seed
  ``seed + i`` (id ``seed-00042``; ``hsv simulate --scenario X --seed 42`` reproduces it), and
* optionally the 32 constant corners of the Table 1 box (id ``corner-07``; reproduced by
  ``hsv simulate --corner 7``).

Each run is simulated by :func:`run_one` (module level, picklable: it runs in whichever process
the executor chose) and returns a plain dict.  The parent process alone writes files:

``<out>/runs/<id>.json``
    One small file per finished run, written atomically (temporary name, then rename): the
    deterministic record (status, metrics under the names of ``metrics.json``, reproduce
    command), the 1-Hz error envelopes (float32, base64) and, apart from the record, the run's
    timings.  A restarted campaign skips every run whose file exists and is valid.
``<out>/campaign.npz``
    The single aggregated file, rebuilt from the per-run files in run order: a JSON document
    (spec, thresholds, records, aggregates) and the envelope arrays.  It holds nothing that
    depends on the executor, the number of workers, timing or interruption, and the zip
    container is written with fixed member timestamps, so equal campaigns give equal bytes.
``<out>/timing.json``
    Wall times (per run and for the session), executor and worker count: not reproducible.
``<out>/envelope.png``, ``<out>/error_histograms.png``
    Figures (:func:`plot_campaign`); ``hsv montecarlo --load campaign.npz`` redraws them.

Executors: a local process pool (``spawn`` start method; one worker = in-process) or an
existing dask.distributed cluster (``executor="dask"``, ``scheduler=ADDRESS``).  CasADi code
generation is not thread-safe (casadi#2463), so parallel work uses processes, each loading the
compiled closed loop from the on-disk cache; the parent warms that cache once before
dispatching so that the workers do not all compile at the same time.
"""
from __future__ import annotations

import argparse
import base64
import dataclasses
import functools
import hashlib
import io
import json
import math
import multiprocessing
import os
import re
import shlex
import signal
import socket
import sys
import threading
import time
import zipfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np

from hsv_casadi.errors import HsvError
from hsv_casadi.params import UNCERTAINTY_NAMES, VehicleParams, field_names

# The simulation modules (CasADi graphs, SciPy) are imported where used, so that registering the
# ``hsv montecarlo`` parser costs nothing for the other subcommands.

#: Format tag of the per-run files and of the aggregated file.
RUN_FORMAT = "hsv-montecarlo-run/1"
CAMPAIGN_FORMAT = "hsv-montecarlo/1"
#: Number of constant corners of the Table 1 box (2^5).
N_CORNERS = 32
#: Width of the envelope windows, s (the envelopes are the maxima over [k, k + 1) s of the 20 Hz history).
ENVELOPE_WINDOW_S = 1.0
#: Names of the envelope arrays (units in the name).
ENVELOPE_NAMES = ("abs_V_error_mps", "abs_gamma_error_deg")
#: Per-run scalars summarized by percentiles (worst value over the scenario's kappa runs).
SCALARS = ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "gamma_error_pct_of_step", "rms_gamma_error_deg",
           "rms_V_error_mps", "max_abs_delta_e_deg", "max_abs_phi_deg", "max_beta_c")
EFFECTORS = ("throttle", "elevator", "nozzle")
PERCENTILES = (5, 50, 95)

_RUN_ID = re.compile(r"^(seed|corner)-(\d+)$")
_DIVERGED_AT = re.compile(r"t = ([0-9.eE+-]+) s")
# One simulation at a time per process: CasADi code generation (done on a process's first run) is not
# thread-safe, so a thread-based executor (e.g. dask workers with several threads) must not overlap runs.
_RUN_LOCK = threading.Lock()


class CampaignError(HsvError, ValueError):
    """A campaign cannot run or load as asked (bad spec, foreign run files, missing dask, bad file)."""


# ---------------------------------------------------------------------------------------------- spec


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign simulates.

    Attributes
    ----------
    scenario : str
        Name in :data:`sims.scenarios.SCENARIOS` (default ``"paper-case2"``).
    runs : int
        Number N of random realizations, >= 0; realization i uses seed ``seed + i``.
    seed : int
        Base seed S, >= 0.
    corners : bool
        Also run the 32 constant corners of the Table 1 box (``uncertainty_corner = 0..31``).
    allocator, controller_kind, backend : str
        Passed unchanged to :class:`sims.scenarios.SimulationOptions`.
    duration : float, optional
        Simulated time override, s (None: the scenario's).
    vehicle : tuple of (name, value)
        :class:`~hsv_casadi.params.VehicleParams` overrides, as ``hsv simulate --set NAME=VALUE``
        (a dict is accepted and sorted by name).
    start : str
        ``"nominal-trim"`` (default) or ``"uncertain-trim"`` (issue 10, :class:`sims.scenarios.SimulationOptions`).
    uncertainty_timescale : float, optional
        Integral time scale of the Table 1 process, s (``math.inf``: constant; None: the default 10 s).
    """

    scenario: str = "paper-case2"
    runs: int = 100
    seed: int = 1
    corners: bool = False
    allocator: str = "closed-form"
    controller_kind: str = "l1"
    duration: Optional[float] = None
    backend: str = "compiled"
    vehicle: tuple = ()
    # issue 10 (l1-scheduled): sims.scenarios.SimulationOptions.start and the Table 1 time scale, s
    # (None: UncertaintySettings' default; math.inf: constant).  Port these marked lines with the split.
    start: str = "nominal-trim"
    uncertainty_timescale: Optional[float] = None

    def __post_init__(self) -> None:
        from .scenarios import SCENARIOS
        if self.scenario not in SCENARIOS:
            raise CampaignError(f"unknown scenario {self.scenario!r}; valid names: {', '.join(SCENARIOS)}")
        for name in ("runs", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise CampaignError(f"{name} must be an integer >= 0, got {v!r}")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "corners", bool(self.corners))
        if self.runs == 0 and not self.corners:
            raise CampaignError("the campaign is empty: ask for runs >= 1 or for the corners")
        if self.duration is not None:
            d = self.duration
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 < d <= 1e5:
                raise CampaignError(f"duration must be in (0, 1e5] s, got {d!r}")
            object.__setattr__(self, "duration", float(d))
        items = self.vehicle.items() if isinstance(self.vehicle, dict) else self.vehicle
        try:
            pairs = tuple(sorted((str(k), float(v)) for k, v in items))
        except (TypeError, ValueError):
            raise CampaignError(f"vehicle must be (name, value) pairs, got {self.vehicle!r}") from None
        object.__setattr__(self, "vehicle", pairs)
        unknown = sorted({k for k, _ in pairs} - set(field_names(VehicleParams)))
        if unknown:
            raise CampaignError(f"unknown vehicle parameter(s) {', '.join(unknown)}; valid names: "
                                f"{', '.join(field_names(VehicleParams))}")
        # Everything SimulationOptions checks (allocator, controller_kind, backend, parameter values).
        self.options("seed", self.seed)

    # -- the run list
    def run_ids(self) -> list:
        """Ids of every run in campaign order: ``seed-SSSSS`` for S..S+N-1, then ``corner-00`` .. ``corner-31``."""
        ids = [seed_id(self.seed + i) for i in range(self.runs)]
        if self.corners:
            ids += [corner_id(k) for k in range(N_CORNERS)]
        return ids

    def scenario_object(self):
        """The :class:`sims.scenarios.Scenario`, with the duration override applied."""
        from .scenarios import SCENARIOS
        sc = SCENARIOS[self.scenario]
        return sc if self.duration is None else dataclasses.replace(sc, duration=self.duration)

    @property
    def effective_duration(self) -> float:
        """Simulated time of every run, s."""
        return float(self.scenario_object().duration)

    @property
    def n_envelope(self) -> int:
        """Number of 1-s envelope windows."""
        return max(1, int(math.ceil(self.effective_duration / ENVELOPE_WINDOW_S - 1e-9)))

    def options(self, kind: str, number: int):
        """The :class:`~sims.scenarios.SimulationOptions` of one run (``kind`` "seed" or "corner")."""
        from .scenarios import SimulationOptions
        try:
            params = VehicleParams().replace(**dict(self.vehicle))
            common = dict(allocator=self.allocator, controller_kind=self.controller_kind, backend=self.backend,
                          params=params, start=self.start)  # issue 10
            if self.uncertainty_timescale is not None:  # issue 10
                from .uncertainty import UncertaintySettings
                common["uncertainty"] = UncertaintySettings(correlation_time=float(self.uncertainty_timescale))
            if kind == "corner":
                # seed 1 is hsv simulate's default; a corner replaces the random realization altogether.
                return SimulationOptions(seed=1, uncertainty_corner=int(number), **common)
            return SimulationOptions(seed=int(number), **common)
        except (ValueError, KeyError) as err:
            raise CampaignError(str(err.args[0] if err.args else err)) from None

    def reproduce_command(self, run_id: str) -> str:
        """The ``hsv simulate`` command that reproduces run ``run_id`` exactly."""
        kind, number = parse_run_id(run_id)
        words = ["hsv", "simulate", "--scenario", self.scenario]
        words += ["--corner", str(number)] if kind == "corner" else ["--seed", str(number)]
        words += ["--allocator", self.allocator, "--controller", self.controller_kind]
        if self.duration is not None:
            words += ["--duration", repr(self.duration)]
        if self.backend != "compiled":
            words += ["--backend", self.backend]
        if self.start != "nominal-trim":  # issue 10
            words += ["--start", self.start]
        if self.uncertainty_timescale is not None:  # issue 10
            ts = self.uncertainty_timescale
            words += ["--uncertainty-timescale", "constant" if ts == math.inf else repr(ts)]
        for name, value in self.vehicle:
            words += ["--set", f"{name}={value!r}"]
        return " ".join(shlex.quote(w) for w in words)

    def to_dict(self) -> dict:
        """JSON-ready fields (``vehicle`` as [name, value] lists)."""
        d = dataclasses.asdict(self)
        d["vehicle"] = [list(p) for p in self.vehicle]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CampaignSpec":
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["vehicle"] = tuple(tuple(p) for p in d.get("vehicle", ()))
        return cls(**d)

    def simulation_key(self) -> dict:
        """The fields that determine each run's result (not the run list): per-run files must match them."""
        d = self.to_dict()
        for k in ("runs", "seed", "corners"):
            d.pop(k)
        return d


def seed_id(seed: int) -> str:
    """Run id of the random realization with ``seed``, e.g. ``seed-00042``.

    Parameters
    ----------
    seed : int
        Seed of the realization, >= 0.
    """
    return f"seed-{int(seed):05d}"


def corner_id(k: int) -> str:
    """Run id of Table 1 corner ``k`` (0..31), e.g. ``corner-07``.

    Parameters
    ----------
    k : int
        Corner index in the order of :func:`sims.uncertainty.corners`.
    """
    return f"corner-{int(k):02d}"


def parse_run_id(run_id: str) -> tuple:
    """``("seed", S)`` or ``("corner", k)`` from a run id.

    Parameters
    ----------
    run_id : str
        ``seed-SSSSS`` or ``corner-KK``.
    """
    m = _RUN_ID.match(str(run_id))
    if not m or (m.group(1) == "corner" and not 0 <= int(m.group(2)) < N_CORNERS):
        raise CampaignError(f"bad run id {run_id!r}: expected seed-<N> or corner-<0..31>")
    return m.group(1), int(m.group(2))


# ---------------------------------------------------------------------------------------------- one run


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the simulation code this process runs: the project's Python sources and the CasADi version.

    Stored with each run (outside the deterministic record) so that a resume can warn when
    the saved runs were made by different code.
    """
    import hsv_casadi
    import allocation
    import trim
    h = hashlib.sha256()
    for pkg in (hsv_casadi, allocation, trim, sys.modules[__package__]):
        root = Path(pkg.__file__).parent
        for f in sorted(root.glob("*.py")):
            h.update(f"{pkg.__name__}/{f.name}\0".encode())
            h.update(f.read_bytes())
    import casadi
    h.update(casadi.__version__.encode())
    return h.hexdigest()[:16]


def error_envelopes(history: dict, n_windows: int) -> dict:
    """|V − V_r| (m/s) and |γ − γ_r| (deg) of one history, decimated to 1 Hz by 1-s maxima, float32.

    Window k covers [k, k + 1) s; windows with no sample hold NaN.

    Parameters
    ----------
    history : dict
        A :class:`sims.closed_loop.RunResult` history ("t", "V_error", "gamma_error").
    n_windows : int
        Number of windows (the campaign's fixed grid).
    """
    t = np.asarray(history["t"], dtype=float)
    idx = np.clip(np.floor(t / ENVELOPE_WINDOW_S + 1e-9).astype(int), 0, n_windows - 1)
    out = {}
    for name, key, scale in (("abs_V_error_mps", "V_error", 1.0), ("abs_gamma_error_deg", "gamma_error", 180 / math.pi)):
        env = np.full(n_windows, -np.inf)
        np.maximum.at(env, idx, np.abs(np.asarray(history[key], dtype=float)) * scale)
        env[np.isneginf(env)] = np.nan
        out[name] = env.astype(np.float32)
    return out


def run_one(spec: CampaignSpec, run_id: str) -> dict:
    """Simulate one run of ``spec`` in the current process and return a plain (picklable) dict.

    Keys: ``id``, ``kind`` ("seed" or "corner"), ``seed`` / ``corner`` (the other is None),
    ``corner_multipliers`` (corners only), ``status`` ("ok" or "diverged"), ``message`` and
    ``diverged_at_s`` (divergence only: when and where, from :class:`SimulationDiverged` or
    from the metrics of a run stopped early), ``metrics`` (one dict per kappa run of the
    scenario, the names of ``metrics.json`` without ``wall_time_s``; empty if the simulation
    raised), ``reproduce`` (an ``hsv simulate`` command), then, outside the deterministic
    record, ``envelopes`` (:func:`error_envelopes`, the worst over kappa runs; NaN where
    nothing was simulated) and ``timing``.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    run_id : str
        ``seed-SSSSS`` or ``corner-KK`` (see :meth:`CampaignSpec.run_ids`).
    """
    from .closed_loop import SimulationDiverged
    from .scenarios import simulate_scenario
    from .uncertainty import corners as table1_corners

    kind, number = parse_run_id(run_id)
    options = spec.options(kind, number)
    scenario = spec.scenario_object()
    record = {"id": run_id, "kind": kind, "seed": number if kind == "seed" else None,
              "corner": number if kind == "corner" else None}
    if kind == "corner":
        record["corner_multipliers"] = dict(zip(UNCERTAINTY_NAMES, map(float, table1_corners(options.uncertainty)[number])))
    n = spec.n_envelope
    envelopes = {k: np.full(n, np.nan, dtype=np.float32) for k in ENVELOPE_NAMES}
    t0 = time.perf_counter()
    with _RUN_LOCK:
        try:
            result = simulate_scenario(scenario, options, progress=False)
        except SimulationDiverged as err:
            result, message = None, str(err)
    elapsed = time.perf_counter() - t0
    if result is None:  # simulate_scenario raised: no metrics, no history
        record.update(status="diverged", message=message, metrics=[])
        wall = []
    else:
        metrics = [_jsonable({k: v for k, v in mt.items() if k != "wall_time_s"}) for mt in result.metrics]
        # A run stopped early reports it in its metrics ("status"/"diverged", kept up to the divergence).
        stopped = [(mt.get("label", ""), mt.get("diverged") or "diverged") for mt in metrics
                   if mt.get("status", "ok") != "ok" or mt.get("diverged")]
        message = None
        if stopped:
            message = stopped[0][1] if len(metrics) == 1 else "; ".join(f"{lb}: {msg}" for lb, msg in stopped)
        record.update(status="diverged" if stopped else "ok", message=message, metrics=metrics)
        wall = [float(mt.get("wall_time_s", math.nan)) for mt in result.metrics]
        for run in result.runs:
            env = error_envelopes(run.history, n)  # NaN in the windows after a divergence
            for k in ENVELOPE_NAMES:
                envelopes[k] = np.fmax(envelopes[k], env[k])
    at = _DIVERGED_AT.search(message) if message else None
    record["diverged_at_s"] = float(at.group(1)) if at else None
    record["reproduce"] = spec.reproduce_command(run_id)
    record["envelopes"] = envelopes
    record["timing"] = {"elapsed_s": elapsed, "simulation_wall_time_s": wall,
                        "worker": f"{socket.gethostname()}:{os.getpid()}", "code": code_fingerprint()}
    return record


def warm_up(spec: CampaignSpec) -> float:
    """Compile (or load) the closed loop of ``spec`` once in this process with a 10-step run; return its time, s.

    The compiled code is cached on disk by content hash, so workers started afterwards only load it.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (its vehicle, allocator, controller and backend select the compiled code).
    """
    from .closed_loop import SimulationDiverged
    from .scenarios import simulate_scenario

    t0 = time.perf_counter()
    options = dataclasses.replace(spec.options("seed", spec.seed), nominal=True)
    short = dataclasses.replace(spec.scenario_object(), duration=10 * options.controller.dt)
    with _RUN_LOCK:
        try:
            simulate_scenario(short, options, progress=False)
        except SimulationDiverged:  # pragma: no cover - 10 steps from trim do not diverge
            pass
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------- files


def _encode(a: np.ndarray) -> dict:
    a = np.ascontiguousarray(a, dtype="<f4")
    return {"dtype": "<f4", "shape": list(a.shape), "base64": base64.b64encode(a.tobytes()).decode("ascii")}


def _decode(d: dict) -> np.ndarray:
    if d.get("dtype") != "<f4":
        raise ValueError(f"unsupported dtype {d.get('dtype')!r}")
    a = np.frombuffer(base64.b64decode(d["base64"], validate=True), dtype="<f4")
    return a.reshape(d["shape"]).copy()


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def run_path(out_dir, run_id: str) -> Path:
    """Path of the per-run file of ``run_id`` in campaign folder ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Campaign folder.
    run_id : str
        Run id.
    """
    return Path(out_dir) / "runs" / f"{run_id}.json"


def save_run(out_dir, spec: CampaignSpec, result: dict) -> Path:
    """Write the :func:`run_one` ``result`` to ``runs/<id>.json`` atomically; return the path.

    Parameters
    ----------
    out_dir : path
        Campaign folder.
    spec : CampaignSpec
        The campaign (its :meth:`~CampaignSpec.simulation_key` is stored to validate resumes).
    result : dict
        Output of :func:`run_one`.
    """
    record = {k: v for k, v in result.items() if k not in ("envelopes", "timing")}
    doc = {"format": RUN_FORMAT, "campaign": spec.simulation_key(), "record": record,
           "envelopes": {k: _encode(result["envelopes"][k]) for k in ENVELOPE_NAMES}, "timing": result.get("timing", {})}
    path = run_path(out_dir, record["id"])
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(path, json.dumps(doc, sort_keys=True).encode())
    return path


def load_run(out_dir, spec: CampaignSpec, run_id: str) -> Optional[dict]:
    """The saved run ``run_id`` as ``{"record", "envelopes", "timing"}``, or None if absent or unreadable.

    Raises :class:`CampaignError` if the file was written by a campaign with a different
    :meth:`~CampaignSpec.simulation_key` (mixing them would be silently wrong).

    Parameters
    ----------
    out_dir : path
        Campaign folder.
    spec : CampaignSpec
        The campaign.
    run_id : str
        Run id.
    """
    path = run_path(out_dir, run_id)
    try:
        doc = json.loads(path.read_bytes())
        if doc.get("format") != RUN_FORMAT or doc["record"]["id"] != run_id:
            return None
        key = doc["campaign"]
        if key != spec.simulation_key():
            diff = ", ".join(f"{k}: {key.get(k)!r} != {v!r}" for k, v in spec.simulation_key().items()
                             if key.get(k) != v)
            raise CampaignError(f"{path} belongs to a different campaign ({diff}); use another --out or delete "
                                "that folder")
        envelopes = {k: _decode(doc["envelopes"][k]) for k in ENVELOPE_NAMES}
        if any(e.shape != (spec.n_envelope,) for e in envelopes.values()):
            return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        if isinstance(err, CampaignError):
            raise
        return None
    return {"record": doc["record"], "envelopes": envelopes, "timing": doc.get("timing", {})}


def _write_npz(path: Path, arrays: dict) -> None:
    """np.savez_compressed without the wall-clock timestamps np.savez puts in the zip members."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, value in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    _atomic_write(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------- aggregates


def percentiles(values) -> dict:
    """``{"n", "p5", "p50", "p95", "max"}`` of the finite ``values`` (numpy's linear interpolation); None if empty.

    Parameters
    ----------
    values : array_like
        One number per run (NaN entries, e.g. diverged runs, are left out).
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    out = {"n": int(v.size)}
    for p in PERCENTILES:
        out[f"p{p}"] = float(np.percentile(v, p)) if v.size else None
    out["max"] = float(v.max()) if v.size else None
    return out


def run_scalars(record: dict) -> dict:
    """The :data:`SCALARS` of one run record: worst value over its kappa runs (NaN if diverged).

    Parameters
    ----------
    record : dict
        A run record (:func:`run_one` output or ``Campaign.records`` entry).
    """
    ms = record.get("metrics") or []
    out = {k: math.nan for k in SCALARS}
    if record.get("status") != "ok" or not ms:
        return out
    for k in ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "gamma_error_pct_of_step", "rms_gamma_error_deg",
              "rms_V_error_mps"):
        out[k] = max(float(m[k]) for m in ms)
    out["max_abs_delta_e_deg"] = max(max(abs(m["delta_e_min_deg"]), abs(m["delta_e_max_deg"])) for m in ms)
    out["max_abs_phi_deg"] = max(max(abs(m["phi_min_deg"]), abs(m["phi_max_deg"])) for m in ms)
    out["max_beta_c"] = max(float(m["beta_c_max"]) for m in ms)
    return out


def _check_thresholds(thresholds) -> dict:
    th = {str(k): float(v) for k, v in (thresholds or {}).items() if v is not None}
    bad = sorted(set(th) - set(SCALARS))
    if bad:
        raise CampaignError(f"unknown threshold(s) {', '.join(bad)}; valid names: {', '.join(SCALARS)}")
    return dict(sorted(th.items()))


def aggregate(records: list, thresholds: Optional[dict] = None) -> dict:
    """Campaign statistics from run records (in campaign order).

    Percentiles (:func:`percentiles`) of every :data:`SCALARS` entry over the runs that did not
    diverge, for the random realizations, the corners and all runs; counts of divergence,
    saturation (runs with any saturated sample and total samples, per effector) and allocator
    fallbacks (metric ``allocator_fallbacks``, 0 where absent); the worst run of each error; and
    the failing runs (diverged, or above a threshold) with their seed/corner and reproduce command.

    Parameters
    ----------
    records : list of dict
        Run records.
    thresholds : dict, optional
        ``{scalar name: limit}``; a run whose :func:`run_scalars` value exceeds a limit fails.
    """
    th = _check_thresholds(thresholds)
    scal = [run_scalars(r) for r in records]
    groups = {"random": [r["kind"] == "seed" for r in records], "corners": [r["kind"] == "corner" for r in records]}
    groups["all"] = [True] * len(records)
    stats = {}
    for k in SCALARS:
        col = np.array([s[k] for s in scal], dtype=float)
        stats[k] = {g: percentiles(col[np.array(mask, dtype=bool)]) for g, mask in groups.items() if any(mask)}
    worst = {}
    for k in ("max_abs_gamma_error_deg", "max_abs_V_error_mps"):
        col = np.array([s[k] for s in scal], dtype=float)
        if np.isfinite(col).any():
            i = int(np.nanargmax(col))
            worst[k] = {"id": records[i]["id"], "value": float(col[i]), "reproduce": records[i]["reproduce"]}
    ok = [r for r in records if r["status"] == "ok"]
    sat = {}
    for e in EFFECTORS:
        per_run = [sum(int(m.get(f"saturated_{e}_samples", 0)) for m in r["metrics"]) for r in ok]
        sat[e] = {"runs": sum(1 for c in per_run if c > 0), "samples": int(sum(per_run))}
    any_sat = sum(1 for r in ok if any(int(m.get(f"saturated_{e}_samples", 0)) > 0
                                        for m in r["metrics"] for e in EFFECTORS))
    fallbacks = [sum(int(m.get("allocator_fallbacks", 0) or 0) for m in r["metrics"]) for r in ok]
    failing = []
    for r, s in zip(records, scal):
        reasons = []
        if r["status"] != "ok":
            reasons.append(r.get("message") or r["status"])
        for k, limit in th.items():
            if math.isfinite(s[k]) and s[k] > limit:
                reasons.append(f"{k} = {s[k]:.6g} > {limit:g}")
        if reasons:
            failing.append({"id": r["id"], "kind": r["kind"], "seed": r["seed"], "corner": r["corner"],
                            "status": r["status"], "diverged_at_s": r.get("diverged_at_s"), "reasons": reasons,
                            "reproduce": r["reproduce"]})
    diverged = [r for r in records if r["status"] == "diverged"]
    return {
        "runs": len(records), "random_runs": sum(groups["random"]), "corner_runs": sum(groups["corners"]),
        "ok": len(ok), "diverged": {"count": len(diverged), "random": sum(r["kind"] == "seed" for r in diverged),
                                    "corners": sum(r["kind"] == "corner" for r in diverged)},
        "percentiles": stats, "worst": worst,
        "saturation": {**sat, "runs_any": any_sat},
        "allocator_fallbacks": {"runs": sum(1 for f in fallbacks if f > 0), "total": int(sum(fallbacks))},
        "thresholds": th, "failing_runs": failing,
    }


# ---------------------------------------------------------------------------------------------- campaign file


@dataclass
class Campaign:
    """A finished campaign as stored in ``campaign.npz`` (:func:`load_campaign`)."""

    spec: CampaignSpec
    thresholds: dict
    records: list  # deterministic run records, campaign order
    aggregates: dict
    t: np.ndarray  # envelope window starts, s
    abs_V_error_mps: np.ndarray  # (runs, len(t)) float32, 1-s maxima of |V - V_r|
    abs_gamma_error_deg: np.ndarray  # (runs, len(t)) float32, 1-s maxima of |gamma - gamma_r|
    path: Optional[Path] = None

    @property
    def ids(self) -> list:
        return [r["id"] for r in self.records]

    @property
    def is_corner(self) -> np.ndarray:
        return np.array([r["kind"] == "corner" for r in self.records], dtype=bool)

    @property
    def is_ok(self) -> np.ndarray:
        return np.array([r["status"] == "ok" for r in self.records], dtype=bool)

    def scalar(self, name: str) -> np.ndarray:
        """Per-run :data:`SCALARS` value (NaN for diverged runs)."""
        return np.array([run_scalars(r)[name] for r in self.records], dtype=float)


def build_campaign_file(out_dir, spec: CampaignSpec, thresholds: Optional[dict] = None) -> Path:
    """Write ``campaign.npz`` from the per-run files, in campaign order; return its path.

    The file has a ``meta_json`` member (UTF-8 JSON bytes as uint8: format, spec, thresholds,
    records, aggregates), the envelope time grid ``t_s``, the envelopes
    ``abs_V_error_mps`` / ``abs_gamma_error_deg`` (float32, runs x windows) and, for
    convenience, the per-run ``max_abs_gamma_error_deg`` / ``max_abs_V_error_mps`` (NaN if
    diverged) and ``is_corner``.  Nothing in it depends on how or when the runs were computed.

    Parameters
    ----------
    out_dir : path
        Campaign folder (with every run of ``spec`` saved).
    spec : CampaignSpec
        The campaign.
    thresholds : dict, optional
        Failure thresholds for :func:`aggregate`.
    """
    records, env = [], {k: [] for k in ENVELOPE_NAMES}
    for rid in spec.run_ids():
        saved = load_run(out_dir, spec, rid)
        if saved is None:
            raise CampaignError(f"run {rid} has no valid file {run_path(out_dir, rid)}; run the campaign first")
        records.append(saved["record"])
        for k in ENVELOPE_NAMES:
            env[k].append(saved["envelopes"][k])
    th = _check_thresholds(thresholds)
    meta = {"format": CAMPAIGN_FORMAT, "spec": spec.to_dict(), "thresholds": th,
            "envelope": {"window_s": ENVELOPE_WINDOW_S, "statistic": "max over [t, t + window) of the 20 Hz history",
                         "runs": "worst over the scenario's kappa runs; NaN for diverged runs"},
            "records": records, "aggregates": aggregate(records, th)}
    scal = [run_scalars(r) for r in records]
    arrays = {
        "meta_json": np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8),
        "t_s": np.arange(spec.n_envelope, dtype=float) * ENVELOPE_WINDOW_S,
        **{k: np.stack(env[k]).astype(np.float32) for k in ENVELOPE_NAMES},
        "max_abs_gamma_error_deg": np.array([s["max_abs_gamma_error_deg"] for s in scal]),
        "max_abs_V_error_mps": np.array([s["max_abs_V_error_mps"] for s in scal]),
        "is_corner": np.array([r["kind"] == "corner" for r in records], dtype=bool),
    }
    path = Path(out_dir) / "campaign.npz"
    _write_npz(path, arrays)
    return path


def load_campaign(path) -> Campaign:
    """Reload a ``campaign.npz`` written by :func:`build_campaign_file`.

    Parameters
    ----------
    path : path
        The file (or its campaign folder).
    """
    p = Path(path)
    if p.is_dir():
        p = p / "campaign.npz"
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta_json"]).decode())
            arrays = {k: z[k] for k in ("t_s",) + ENVELOPE_NAMES}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as err:
        raise CampaignError(f"cannot load campaign file {p}: {err}") from None
    if meta.get("format") != CAMPAIGN_FORMAT:
        raise CampaignError(f"{p} is not a campaign file (format {meta.get('format')!r}, expected {CAMPAIGN_FORMAT!r})")
    return Campaign(CampaignSpec.from_dict(meta["spec"]), meta["thresholds"], meta["records"], meta["aggregates"],
                    arrays["t_s"], arrays["abs_V_error_mps"], arrays["abs_gamma_error_deg"], p)


# ---------------------------------------------------------------------------------------------- figures


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _groups(campaign: Campaign):
    corner = campaign.is_corner
    ok = campaign.is_ok
    for label, mask in (("random realizations", ~corner), ("Table 1 corners", corner)):
        yield label, mask & ok, int(mask.sum())


def campaign_figures(campaign: Campaign) -> dict:
    """Figures of a campaign: ``envelope`` (median and 5–95 % band over time) and ``error_histograms``.

    Parameters
    ----------
    campaign : Campaign
        From :func:`load_campaign` (or :attr:`CampaignOutcome.campaign`).
    """
    plt = _plt()
    spec = campaign.spec
    title = f"{spec.scenario}: {spec.runs} random realizations" + (" + 32 Table 1 corners" if spec.corners else "")
    figs = {}
    t = np.asarray(campaign.t, dtype=float)
    te = np.r_[t, t[-1] + ENVELOPE_WINDOW_S] if t.size else t
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    panels = ((campaign.abs_V_error_mps, "|V − V_r| [m/s]", "(a) velocity tracking error"),
              (campaign.abs_gamma_error_deg, "|γ − γ_r| [deg]", "(b) flight-path tracking error"))
    colors = ("C0", "C1")
    for ax, (env, ylabel, tag) in zip(axes, panels):
        for (label, mask, n_all), color in zip(_groups(campaign), colors):
            if not mask.any():
                continue
            e = np.asarray(env, dtype=float)[mask]
            lo, med, hi = (np.r_[v, v[-1]] for v in np.nanpercentile(e, [5, 50, 95], axis=0))
            ax.fill_between(te, lo, hi, step="post", color=color, alpha=0.25, lw=0,
                            label=f"{label}: 5–95 % ({int(mask.sum())} runs)")
            ax.plot(te, med, drawstyle="steps-post", color=color, lw=1.2, label=f"{label}: median")
        ax.set_ylabel(ylabel)
        ax.set_title(tag, loc="left", fontsize=10)
        if ax.get_lines():
            ax.set_yscale("log")  # the errors span orders of magnitude between steps and across runs
            top = float(np.nanmax(np.asarray(env, dtype=float)[campaign.is_ok]))
            if np.isfinite(top) and top > 0:
                ax.set_ylim(bottom=max(ax.get_ylim()[0], 1e-5 * top))  # converged corners reach 1e-10
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7, loc="upper left", ncol=2)
    fig.suptitle(f"{title}\ntracking-error envelope (maxima over 1-s windows)", fontsize=11)
    figs["envelope"] = fig

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, (name, xlabel) in zip(axes, (("max_abs_gamma_error_deg", "max |γ − γ_r| [deg]"),
                                         ("max_abs_V_error_mps", "max |V − V_r| [m/s]"))):
        values = campaign.scalar(name)
        finite = values[np.isfinite(values)]
        if finite.size:
            bins = min(30, max(5, int(math.sqrt(finite.size)) * 2))
            wide = finite.min() > 0 and finite.max() > 30 * finite.min()  # e.g. corners far out: log bins
            edges = (np.geomspace(finite.min(), finite.max(), bins + 1) if wide
                     else np.histogram_bin_edges(finite, bins=bins))
            if wide:
                ax.set_xscale("log")
            for (label, mask, n_all), color in zip(_groups(campaign), colors):
                if mask.any():
                    ax.hist(values[mask], bins=edges, color=color, alpha=0.6, label=f"{label} ({int(mask.sum())})")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no run finished", transform=ax.transAxes, ha="center")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("runs [-]")
        ax.grid(alpha=0.3)
    n_div = campaign.aggregates["diverged"]["count"]
    fig.suptitle(f"{title}: peak tracking errors" + (f" ({n_div} diverged runs not shown)" if n_div else ""),
                 fontsize=11)
    figs["error_histograms"] = fig
    return figs


def plot_campaign(loaded: Campaign, out_dir) -> dict:
    """Write the :func:`campaign_figures` as ``<name>.png`` in ``out_dir``; return ``{name_png: path}``.

    Parameters
    ----------
    loaded : Campaign
        From :func:`load_campaign`.
    out_dir : path
        Output folder (created).
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fig in campaign_figures(loaded).items():
        paths[f"{name}_png"] = out / f"{name}.png"
        fig.savefig(paths[f"{name}_png"], dpi=110)
        plt.close(fig)
    return paths


# ---------------------------------------------------------------------------------------------- executors


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: let the parent alone handle it (it cancels and shuts down).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local_results(spec: CampaignSpec, ids: list, workers: int) -> Iterator[dict]:
    if workers == 1:
        for rid in ids:
            yield run_one(spec, rid)
        return
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init)
    try:
        futures = {pool.submit(run_one, spec, rid): rid for rid in ids}
        for fut in as_completed(futures):
            yield _result(fut, futures[fut])
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _result(fut, rid):
    try:
        return fut.result()
    except (KeyboardInterrupt, NotImplementedError):
        raise
    except Exception as err:
        raise CampaignError(f"run {rid} failed: {type(err).__name__}: {err}") from err


def _dask_results(spec: CampaignSpec, ids: list, scheduler: str) -> Iterator[dict]:
    try:
        import distributed
    except ImportError:
        raise CampaignError("executor 'dask' needs the 'distributed' package: pip install distributed "
                            "(or pip install 'hsv-casadi[dask]')") from None
    try:
        client = distributed.Client(scheduler, timeout=30, set_as_default=False)
    except (OSError, TimeoutError) as err:
        raise CampaignError(f"cannot connect to the dask scheduler at {scheduler}: {err}") from None
    futures = []
    try:
        futures = client.map(run_one, [spec] * len(ids), ids, key=[f"hsv-montecarlo-{rid}-{os.getpid()}-{time.time_ns()}"
                                                                   for rid in ids], pure=False)
        names = {f.key: rid for f, rid in zip(futures, ids)}
        for fut in distributed.as_completed(futures, loop=client.loop):
            yield _result(fut, names[fut.key])
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
        client.close()


# ---------------------------------------------------------------------------------------------- progress


class _Progress:
    """``label [#####.....] done/total runs  rate runs/s  ETA m:ss`` on stderr, redrawn as results arrive."""

    def __init__(self, total: int, done: int, enabled: bool, label: str, stream=None):
        self.total, self.done, self.start_done = total, done, done
        self.enabled, self.label = enabled, label
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.last = -1.0
        self.draw(force=True)

    def step(self) -> None:
        self.done += 1
        self.draw(force=self.done >= self.total)

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        elapsed = now - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 and new else 0.0
        eta = f"{_hms((self.total - self.done) / rate)}" if rate > 0 else "?"
        frac = self.done / self.total if self.total else 1.0
        filled = int(frac * 30)
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {self.done}/{self.total} runs  "
                          f"{rate:.2f} runs/s  ETA {eta}  ")
        if self.done >= self.total:
            self.stream.write(f"(elapsed {_hms(elapsed)})\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


# ---------------------------------------------------------------------------------------------- campaign


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did: the loaded result, which runs it computed or reused, and the files."""

    campaign: Campaign
    path: Path
    computed: list
    skipped: list
    timing_path: Path
    figures: dict = field(default_factory=dict)
    wall_time_s: float = 0.0


def _check_executor(executor: str, workers: Optional[int], scheduler: Optional[str]) -> None:
    if executor not in ("local", "dask"):
        raise CampaignError(f"executor must be 'local' or 'dask', got {executor!r}")
    if executor == "dask" and not scheduler:
        raise CampaignError("executor 'dask' needs the scheduler address (--scheduler ADDRESS)")
    if executor == "local" and scheduler:
        raise CampaignError("--scheduler is only used with --executor dask")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"workers must be an integer >= 1, got {workers!r}")


def run_campaign(spec: CampaignSpec, out_dir, *, executor: str = "local", workers: Optional[int] = None,
                 scheduler: Optional[str] = None, thresholds: Optional[dict] = None, progress: bool = True,
                 plots: bool = True, on_result: Optional[Callable[[dict], None]] = None) -> CampaignOutcome:
    """Run (or resume) a campaign into ``out_dir`` and build its ``campaign.npz``.

    Runs whose ``runs/<id>.json`` already exists and is valid are not recomputed.  An
    interruption (Ctrl-C, or an exception from ``on_result``) cancels the pending runs and
    propagates; the finished ones stay saved, so calling again resumes.

    Parameters
    ----------
    spec : CampaignSpec
        What to simulate.
    out_dir : path
        Campaign folder (created).
    executor : str
        ``"local"`` (process pool, default) or ``"dask"`` (an existing dask.distributed cluster).
    workers : int, optional
        Local pool size (default ``os.cpu_count()``); 1 runs in this process.  Ignored by dask.
    scheduler : str, optional
        Address of the dask scheduler (required with ``executor="dask"``), e.g. ``tcp://10.0.0.5:8786``.
    thresholds : dict, optional
        ``{scalar name: limit}`` marking runs above a limit as failing (see :func:`aggregate`).
    progress : bool
        Progress bar on stderr.
    plots : bool
        Write the figures (:func:`plot_campaign`).
    on_result : callable(dict), optional
        Called with each new :func:`run_one` result after its file is saved.
    """
    _check_executor(executor, workers, scheduler)
    th = _check_thresholds(thresholds)
    t_start = time.perf_counter()
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    ids = spec.run_ids()
    saved = {}
    for rid in ids:
        s = load_run(out, spec, rid)
        if s is not None:
            saved[rid] = s
    pending = [rid for rid in ids if rid not in saved]
    skipped = [rid for rid in ids if rid in saved]
    stale = [rid for rid in skipped if saved[rid]["timing"].get("code", code_fingerprint()) != code_fingerprint()]
    if stale:
        print(f"hsv montecarlo: warning: {len(stale)} saved runs (e.g. {stale[0]}) were made by different code "
              f"than this one (fingerprint {code_fingerprint()}); delete {out / 'runs'} to recompute them",
              file=sys.stderr)
    n_workers = 1 if executor == "local" and len(pending) <= 1 else min(workers or os.cpu_count() or 1, max(1, len(pending)))
    warm = 0.0
    computed = []
    timings = {rid: saved[rid]["timing"] for rid in skipped}
    if pending:
        if spec.backend == "compiled":
            warm = warm_up(spec)
        label = f"hsv montecarlo {spec.scenario}"
        bar = _Progress(len(ids), len(skipped), progress, label)
        results = (_dask_results(spec, pending, scheduler) if executor == "dask"
                   else _local_results(spec, pending, n_workers))
        try:
            for result in results:
                save_run(out, spec, result)
                computed.append(result["id"])
                timings[result["id"]] = result.get("timing", {})
                bar.step()
                if on_result is not None:
                    on_result(result)
        finally:
            results.close()
            bar.close()
    path = build_campaign_file(out, spec, th)
    campaign = load_campaign(path)
    figures = plot_campaign(campaign, out) if plots else {}
    wall = time.perf_counter() - t_start
    timing = {"executor": executor, "scheduler": scheduler, "workers": n_workers if executor == "local" else None,
              "runs": len(ids), "computed": len(computed), "skipped": len(skipped), "stale_code": stale,
              "code": code_fingerprint(), "warm_up_s": warm,
              "session_wall_time_s": wall,
              "runs_per_s": len(computed) / wall if computed and wall > 0 else None,
              "per_run": {rid: timings.get(rid, {}) for rid in ids}}
    timing_path = out / "timing.json"
    _atomic_write(timing_path, json.dumps(timing, indent=1).encode())
    new = set(computed)
    return CampaignOutcome(campaign, path, [r for r in ids if r in new], skipped, timing_path, figures, wall)


# ---------------------------------------------------------------------------------------------- summary and CLI


def format_summary(campaign: Campaign, max_failing: int = 20) -> str:
    """A readable summary table of a campaign (percentiles, counts, failing runs).

    Parameters
    ----------
    campaign : Campaign
        From :func:`load_campaign`.
    max_failing : int
        List at most this many failing runs (the rest are counted).
    """
    a, s = campaign.aggregates, campaign.spec
    seeds = f"seeds {s.seed}..{s.seed + s.runs - 1}" if s.runs else "no random runs"
    lines = [f"Monte Carlo campaign {s.scenario}: {s.runs} random realizations ({seeds})"
             + (" + 32 Table 1 corners" if s.corners else "")
             + f", allocator {s.allocator}, controller {s.controller_kind}, {s.effective_duration:g} s per run"
             + ("".join(f", {k}={v:g}" for k, v in s.vehicle))]
    rows = (("max_abs_gamma_error_deg", "max |γ−γ_r| [deg]", ".4g"), ("max_abs_V_error_mps", "max |V−V_r| [m/s]", ".4g"),
            ("max_abs_delta_e_deg", "max |δ_e| [deg]", ".4g"), ("max_abs_phi_deg", "max |φ| [deg]", ".4g"),
            ("max_beta_c", "max β_c [-]", ".4g"))
    lines.append(f"  {'':<20} {'runs':<8} {'n':>5} {'p5':>10} {'p50':>10} {'p95':>10} {'max':>10}")
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    for key, label, f in rows:
        for g, st in a["percentiles"][key].items():
            if g == "all" and len(a["percentiles"][key]) == 2:
                continue  # one group only: "all" repeats it
            lines.append(f"  {label:<20} {g:<8} {st['n']:>5} {fmt(st['p5'], f):>10} {fmt(st['p50'], f):>10} "
                         f"{fmt(st['p95'], f):>10} {fmt(st['max'], f):>10}")
            label = ""
    d = a["diverged"]
    lines.append(f"  diverged: {d['count']} of {a['runs']} (random {d['random']}, corners {d['corners']})")
    sat = a["saturation"]
    lines.append("  saturated: " + ", ".join(f"{e} {sat[e]['runs']} runs ({sat[e]['samples']} samples)" for e in EFFECTORS)
                 + f"; any effector: {sat['runs_any']} runs")
    fb = a["allocator_fallbacks"]
    lines.append(f"  allocator fallbacks: {fb['total']} in {fb['runs']} runs")
    for k, w in a["worst"].items():
        lines.append(f"  worst {k}: {w['value']:.4g} in {w['id']}  ({w['reproduce']})")
    if a["thresholds"]:
        lines.append("  thresholds: " + ", ".join(f"{k} <= {v:g}" for k, v in a["thresholds"].items()))
    lines.append(f"  failing runs: {len(a['failing_runs'])}")
    for f in a["failing_runs"][:max_failing]:
        who = f"seed {f['seed']}" if f["kind"] == "seed" else f"corner {f['corner']}"
        lines.append(f"    {f['id']} ({who}): {'; '.join(f['reasons'])}")
        lines.append(f"      reproduce: {f['reproduce']}")
    if len(a["failing_runs"]) > max_failing:
        lines.append(f"    ... and {len(a['failing_runs']) - max_failing} more (all are in the aggregate JSON, --json)")
    return "\n".join(lines)


def _parse_timescale(text):
    """issue 10: ``--uncertainty-timescale`` as seconds, math.inf or None (checked like hsv simulate)."""
    from hsv_casadi.cli import parse_timescale
    return parse_timescale(text)


def _parse_vehicle(pairs) -> tuple:
    """``--set`` pairs as sorted (name, value) overrides, checked like ``hsv simulate --set``."""
    from hsv_casadi.cli import _parse_set  # one parser for every command (validates names and values)
    params = _parse_set(pairs)
    from hsv_casadi.params import VehicleParams
    default = VehicleParams()
    return tuple(sorted((f, getattr(params, f)) for f in vars(params) if getattr(params, f) != getattr(default, f)))


def add_montecarlo_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``montecarlo`` subcommand to an ``argparse`` subparsers object; return its parser.

    The parser's default ``func`` is :func:`cmd_montecarlo`.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``parser.add_subparsers()``.
    """
    p = subparsers.add_parser("montecarlo", help="Monte Carlo robustness campaign over the Table 1 uncertainty",
                              description="Run N seeded realizations of the Table 1 uncertainty (seeds S..S+N-1) and "
                              "optionally the 32 box corners; resume an interrupted campaign by rerunning the command.")
    p.add_argument("--scenario", default="paper-case2",
                   help="a name in sims.scenarios.SCENARIOS: paper-case1, paper-case2 (default)")
    p.add_argument("--runs", type=int, default=100, help="random realizations N (default 100)")
    p.add_argument("--seed", type=int, default=1, help="base seed S: realization i uses seed S+i (default 1)")
    p.add_argument("--corners", action="store_true", help="also run the 32 constant corners of the Table 1 box")
    p.add_argument("--allocator", choices=("closed-form", "qp"), default="closed-form", help="allocator (default closed-form)")
    from hsv_casadi.cli import _add_run_flags  # issue 10: --controller, --start, --uncertainty-timescale
    _add_run_flags(p)
    p.add_argument("--workers", type=int, help="local worker processes (default: CPU count; 1 = in-process)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool (default) or an existing dask.distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address, e.g. tcp://host:8786 (--executor dask)")
    p.add_argument("--duration", type=float, help="simulated time per run, s (default: the scenario's)")
    p.add_argument("--backend", choices=("compiled", "vm"), default="compiled", help="closed-loop backend (default compiled)")
    p.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   help="override a vehicle parameter (SI) in every run, as in hsv simulate")
    p.add_argument("--max-gamma-error-deg", type=float, metavar="X", help="mark runs with max |γ−γ_r| > X deg as failing")
    p.add_argument("--max-V-error-mps", type=float, metavar="X", help="mark runs with max |V−V_r| > X m/s as failing")
    p.add_argument("--out", metavar="DIR", help="campaign folder (default results/montecarlo-SCENARIO; "
                   "with --load: the file's folder)")
    p.add_argument("--load", metavar="FILE", help="reload a campaign.npz: print its summary and redraw the figures")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--json", action="store_true", help="print the aggregate JSON instead of the summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_montecarlo)
    return p


def cmd_montecarlo(args) -> int:
    """Run ``hsv montecarlo`` from parsed ``args`` (see :func:`add_montecarlo_parser`); return the exit code.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    if args.load:
        campaign = load_campaign(args.load)
        out = Path(args.out) if args.out else campaign.path.parent
        files = {"campaign": campaign.path}
    else:
        th = {"max_abs_gamma_error_deg": args.max_gamma_error_deg, "max_abs_V_error_mps": args.max_V_error_mps}
        spec = CampaignSpec(scenario=args.scenario, runs=args.runs, seed=args.seed, corners=args.corners,
                            allocator=args.allocator, controller_kind=args.controller, duration=args.duration,
                            backend=args.backend, vehicle=_parse_vehicle(args.set),
                            start=args.start, uncertainty_timescale=_parse_timescale(args.uncertainty_timescale))  # issue 10
        out = Path(args.out or f"results/montecarlo-{spec.scenario}")
        _check_executor(args.executor, args.workers, args.scheduler)
        if not args.quiet:
            print(f"hsv montecarlo: {len(spec.run_ids())} runs of {spec.scenario} into {out} "
                  f"({args.executor}{'' if args.executor == 'local' else ' ' + str(args.scheduler)})", file=sys.stderr)
        try:
            outcome = run_campaign(spec, out, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                                   thresholds=th, progress=not args.quiet, plots=False)
        except NotImplementedError as err:
            raise CampaignError(str(err)) from None
        except KeyboardInterrupt:
            done = sum(1 for rid in spec.run_ids() if run_path(out, rid).exists())
            print(f"hsv montecarlo: interrupted with {done} of {len(spec.run_ids())} runs saved in {out / 'runs'}; "
                  "rerun the same command to resume", file=sys.stderr)
            return 130
        campaign = outcome.campaign
        files = {"campaign": outcome.path, "timing": outcome.timing_path}
    if not args.no_plots:
        files.update(plot_campaign(campaign, out))
    if args.json:
        print(json.dumps({**campaign.aggregates, "files": {k: str(v) for k, v in files.items()}}))
    else:
        print(format_summary(campaign))
        for p in files.values():
            print(f"wrote {p}" if not args.load or p != campaign.path else f"loaded {p}")
    return 0
