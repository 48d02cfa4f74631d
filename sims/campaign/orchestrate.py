"""Run (or resume) a campaign: reuse the saved runs, compute the rest on an executor, build the campaign file."""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from hsv_casadi.core.progress import text_progress
from hsv_casadi.core.output_folder import write_file

from .executors import check_executor, default_workers, executor_results, open_executor
from .figures import plot_campaign
from .run import code_fingerprint, run_batch, warm_up
from .spec import STUDY_FILE, CampaignError, CampaignSpec, check_run_count, check_thresholds

#: Most runs per executor task: enough to share the set-up, few enough that a lost task costs little.
MAX_BATCH = 16


def default_batch(pending: int, workers: int) -> int:
    """Runs per task: about four tasks per worker (load balance), at most :data:`MAX_BATCH`.

    Parameters
    ----------
    pending : int
        Runs to compute.
    workers : int
        Workers computing them.
    """
    return max(1, min(MAX_BATCH, -(-pending // (4 * max(1, workers)))))
from .storage import Campaign, atomic_write, build_campaign_file, check_writable, load_campaign, load_run, save_run
from .table import write_table


@dataclass(frozen=True)
class CampaignOutcome:
    """What :func:`run_campaign` did: the loaded result, which runs it computed or reused, and the files."""

    campaign: Campaign
    path: Path
    computed: list
    skipped: list
    timing_path: Path
    figures: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    table: dict = field(default_factory=dict)  # runs.csv, runs.schema.json (and runs.parquet): their paths


def run_campaign(spec: CampaignSpec, out_dir, *, executor: str = "local", workers: Optional[int] = None,
                 scheduler: Optional[str] = None, thresholds: Optional[dict] = None, progress: bool = True,
                 plots: bool = True, on_result: Optional[Callable[[dict], None]] = None,
                 allow_large: bool = False, batch: Optional[int] = None) -> CampaignOutcome:
    """Run (or resume) a campaign into ``out_dir`` and build its ``campaign.npz``.

    Runs whose ``runs/<id>.json`` already exists and is valid are not recomputed.  An
    interruption (Ctrl-C, or an exception from ``on_result``) cancels the pending runs and
    propagates; the finished ones stay saved, so calling again resumes.  Every check (spec
    size, thresholds, executor, scheduler address, writable folder) runs before any simulation.

    Parameters
    ----------
    spec : CampaignSpec
        What to simulate.
    out_dir : path
        Campaign folder (created).
    executor : str
        ``"local"`` (process pool, default) or ``"dask"`` (a dask.distributed cluster).
    workers : int, optional
        Local pool or local dask cluster size (default ``os.cpu_count()``); 1 runs in this process.
        Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing dask scheduler, e.g. ``tcp://10.0.0.5:8786``; with ``executor="dask"``
        and no address, a ``distributed.LocalCluster`` of ``workers`` processes is started and closed.
    thresholds : dict, optional
        ``{scalar name: limit}`` marking runs above a limit as failing (see
        :func:`~sims.campaign.aggregate.aggregate`); limits finite and >= 0.
    progress : bool
        Progress bar on stderr.
    plots : bool
        Write the figures (:func:`~sims.campaign.figures.plot_campaign`).
    on_result : callable(dict), optional
        Called with each new :func:`~sims.campaign.run.run_one` result after its file is saved.
    allow_large : bool
        Allow more than :data:`~sims.campaign.spec.MAX_RUNS` runs.
    batch : int, optional
        Runs per executor task (:func:`~sims.campaign.run.run_batch`); None: :func:`default_batch`.
        The campaign file is the same whatever the batching.
    """
    check_run_count(spec, allow_large)
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise CampaignError(f"batch must be an integer >= 1, got {batch!r}")
    check_executor(executor, workers, scheduler)
    th = check_thresholds(thresholds)
    t_start = time.perf_counter()
    out = check_writable(out_dir)
    if spec.study is not None:
        write_study_file(out, spec)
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
    n_workers = default_workers(workers, len(pending))
    warm = 0.0
    computed = []
    timings = {rid: saved[rid]["timing"] for rid in skipped}
    if pending:
        bar = text_progress(f"hsv montecarlo {spec.scenario}", unit="runs", start=len(skipped)) if progress else None
        with open_executor(executor, n_workers, scheduler) as (pool, window):  # a bad scheduler fails before the warm-up
            if spec.backend == "compiled":
                warm = warm_up(spec)
            size = batch or default_batch(len(pending), n_workers)
            batches = [pending[i:i + size] for i in range(0, len(pending), size)]
            results = executor_results(pool, run_batch, spec, batches, window)
            try:
                for records in results:
                    for result in records:
                        save_run(out, spec, result)
                        computed.append(result["id"])
                        timings[result["id"]] = result.get("timing", {})
                        if bar:
                            bar(len(skipped) + len(computed), len(ids))
                        if on_result is not None:
                            on_result(result)
            finally:
                results.close()
    path = build_campaign_file(out, spec, th)
    campaign = load_campaign(path)
    figures = plot_campaign(campaign, out) if plots else {}
    wall = time.perf_counter() - t_start
    timing = {"executor": executor, "scheduler": scheduler, "workers": None if scheduler else n_workers,
              "runs": len(ids), "computed": len(computed), "skipped": len(skipped), "stale_code": stale,
              "code": code_fingerprint(), "warm_up_s": warm,
              "session_wall_time_s": wall,
              "runs_per_s": len(computed) / wall if computed and wall > 0 else None,
              "per_run": {rid: timings.get(rid, {}) for rid in ids}}
    timing_path = out / "timing.json"
    atomic_write(timing_path, json.dumps(timing, indent=1).encode())
    table = write_table(campaign, out, {rid: t["elapsed_s"] for rid, t in timing["per_run"].items()
                                        if isinstance(t, dict) and isinstance(t.get("elapsed_s"), (int, float))})
    new = set(computed)
    return CampaignOutcome(campaign, path, [r for r in ids if r in new], skipped, timing_path, figures, wall, table)


def study_campaign(study, out_dir, runs: int = 100, seed: int = 1, corners: bool = False, **kwargs) -> CampaignOutcome:
    """A Monte Carlo campaign of a study; returns what :func:`run_campaign` returns.

    Parameters
    ----------
    study : sims.study.Study
        What every run flies; each run sets its own seed or corner.
    out_dir : path
        The campaign folder (it also gets the study as ``study.toml``).
    runs, seed, corners :
        ``runs`` realizations with seeds ``seed`` .. ``seed + runs - 1``, and the corners of the
        study's uncertainty box if ``corners``.
    kwargs :
        As :func:`run_campaign` (executor, workers, thresholds, progress, plots, ...).
    """
    return run_campaign(CampaignSpec(study=study, runs=runs, seed=seed, corners=corners), out_dir, **kwargs)


def write_study_file(out: Path, spec: CampaignSpec) -> Path:
    """The campaign's study as ``OUT/study.toml`` (its runs' reproduce commands name it).

    A folder that already holds another study's file is refused: its runs belong to that study.
    """
    path = Path(out) / STUDY_FILE
    text = spec.study.to_toml()
    if os.path.lexists(path):
        if path.is_symlink() or not path.is_file() or path.read_bytes() != text.encode():
            raise CampaignError(f"{path} holds another study (or is not a plain file); use another --out for this "
                                "campaign")
        return path
    return write_file(path, text, flag="campaign file")
