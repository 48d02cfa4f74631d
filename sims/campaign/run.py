"""One run of a campaign (:func:`run_one`), executed in whichever process the executor chose."""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import socket
import sys
import threading
import time
from pathlib import Path

import casadi
import numpy as np

import allocation
import hsv_casadi
import sims
import trim
from sims.closed_loop import SimulationDiverged
from sims.scenarios import clear_prefetched, prefetch_uncertainty, simulate_scenario
from sims.uncertainty import corners as table1_corners

from .spec import ENVELOPE_NAMES, ENVELOPE_WINDOW_S, CampaignSpec, parse_run_id
from .table import realization_statistics

# One simulation at a time per process: CasADi code generation (done on a process's first run) is not
# thread-safe, so a thread-based executor (e.g. dask workers with several threads) must not overlap runs.
_RUN_LOCK = threading.Lock()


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
    h = hashlib.sha256()
    for pkg in (hsv_casadi, allocation, trim, sims):
        root = Path(pkg.__file__).parent
        for f in sorted(root.rglob("*.py")):
            h.update(f"{pkg.__name__}/{f.relative_to(root).as_posix()}\0".encode())
            h.update(f.read_bytes())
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
    ``diverged_at_s`` (divergence only: why, and the simulated time of the first bad step as
    carried by :class:`~sims.closed_loop.SimulationDiverged` or :class:`~sims.closed_loop.RunResult`),
    ``metrics`` (one dict per kappa run of the scenario, the names of ``metrics.json`` without
    ``wall_time_s`` and ``reference_steps``; empty if the simulation raised), ``reproduce`` (an ``hsv simulate``
    command), then, outside the deterministic record, ``envelopes`` (:func:`error_envelopes`,
    the worst over kappa runs; NaN where nothing was simulated), ``multipliers`` (the mean, minimum and
    maximum of each multiplier of the run's realization, for the campaign table; absent if the simulation
    raised) and ``timing``.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    run_id : str
        ``seed-SSSSS`` or ``corner-KK`` (see :meth:`CampaignSpec.run_ids`).
    """
    kind, number = parse_run_id(run_id, spec.n_corners)
    options = spec.options(kind, number)
    scenario = spec.scenario_object()
    record = {"id": run_id, "kind": kind, "seed": number if kind == "seed" else None,
              "corner": number if kind == "corner" else None}
    if kind == "corner":
        record["corner_multipliers"] = dict(zip(options.uncertainty.parameters,
                                                map(float, table1_corners(options.uncertainty)[number])))
    n = spec.n_envelope
    envelopes = {k: np.full(n, np.nan, dtype=np.float32) for k in ENVELOPE_NAMES}
    t0 = time.perf_counter()
    with _RUN_LOCK:
        try:
            result = simulate_scenario(scenario, options, progress=False)
        except SimulationDiverged as err:
            result, message, diverged_at = None, str(err), err.time_s
    elapsed = time.perf_counter() - t0
    if result is None:  # simulate_scenario raised: no metrics, no history
        record.update(status="diverged", message=message, metrics=[])
        wall = []
    else:
        # The record is deterministic (no wall time) and keeps the campaign file's format: the per-step
        # response metrics stay in each run's metrics.json (its reproduce command writes them).
        metrics = [_jsonable({k: v for k, v in mt.items() if k not in ("wall_time_s", "reference_steps")})
                   for mt in result.metrics]
        # A run stopped early says so in its RunResult (when) and its metrics (why, kept up to the divergence).
        stopped = [(mt.get("label", ""), mt.get("diverged") or "diverged", run.diverged_at_s)
                   for mt, run in zip(metrics, result.runs) if mt.get("status", "ok") != "ok" or mt.get("diverged")]
        message = diverged_at = None
        if stopped:
            message = stopped[0][1] if len(metrics) == 1 else "; ".join(f"{lb}: {msg}" for lb, msg, _ in stopped)
            diverged_at = stopped[0][2]
        record.update(status="diverged" if stopped else "ok", message=message, metrics=metrics)
        wall = [float(mt.get("wall_time_s", math.nan)) for mt in result.metrics]
        record["multipliers"] = realization_statistics(result.uncertainty_t, result.uncertainty,
                                                       options.uncertainty.parameters, scenario.duration)
        for run in result.runs:
            env = error_envelopes(run.history, n)  # NaN in the windows after a divergence
            for k in ENVELOPE_NAMES:
                envelopes[k] = np.fmax(envelopes[k], env[k])
    record["diverged_at_s"] = None if diverged_at is None else float(diverged_at)
    record["reproduce"] = spec.reproduce_command(run_id)
    record["envelopes"] = envelopes
    record["timing"] = {"elapsed_s": elapsed, "simulation_wall_time_s": wall,
                        "worker": f"{socket.gethostname()}:{os.getpid()}", "code": code_fingerprint()}
    return record


def run_batch(spec: CampaignSpec, run_ids) -> list:
    """:func:`run_one` for each of ``run_ids`` in this process, their uncertainty sampled together first.

    The records are those :func:`run_one` returns alone, bit for bit (the batched sampling is
    exact), so the campaign file does not depend on how runs are grouped.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    run_ids : sequence of str
        Ids of :meth:`CampaignSpec.run_ids`.
    """
    scenario = spec.scenario_object()
    options = [spec.options(*parse_run_id(rid, spec.n_corners)) for rid in run_ids]
    with _RUN_LOCK:
        prefetch_uncertainty(scenario.duration, [o for o in options if not o.nominal and o.uncertainty_corner is None])
    try:
        return [run_one(spec, rid) for rid in run_ids]
    finally:
        with _RUN_LOCK:
            clear_prefetched()


def warm_up(spec: CampaignSpec) -> float:
    """Compile (or load) the closed loop of ``spec`` once in this process with a 10-step run; return its time, s.

    The compiled code is cached on disk by content hash, so workers started afterwards only load it.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (its vehicle, allocator, controller and backend select the compiled code).
    """
    t0 = time.perf_counter()
    options = dataclasses.replace(spec.options("seed", spec.seed), nominal=True)
    short = dataclasses.replace(spec.scenario_object(), duration=10 * options.controller.dt)
    with _RUN_LOCK:
        try:
            simulate_scenario(short, options, progress=False)
        except SimulationDiverged:  # pragma: no cover - 10 steps from trim do not diverge
            pass
    return time.perf_counter() - t0
