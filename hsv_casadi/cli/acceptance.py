"""Issue 11's speed-up ratios, measured interleaved: reference loop, target, reference loop, in rounds (``hsv bench --acceptance-rounds``).

A ratio of two times measured minutes apart is only as good as the machine's steadiness between
them; on a shared host whose speed changes from one minute to the next (the compiled code and the
interpreter do not even slow down alike), a ratio of best figures taken at different moments can be
off by 1.5x either way.  Here each round times the reference loops, then the target (the whole
``hsv simulate --nominal --no-plots`` process, best of three, and optionally a campaign), then the
references again, and divides the target by the mean of the references around it.  The verdict
uses the median round.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

from .numpy_reference import time_numpy_loop
from .python_reference import time_python_loop

#: Issue 11's acceptance: whole process and 100-run campaign (2 workers) against the plain NumPy loop.
TARGETS = {"whole_process": 200.0, "campaign": 700.0}
#: The loops the ratios are quoted against (name -> timer of a short nominal flight).
REFERENCE_TIMERS: dict = {"numpy_handwritten_reference": time_numpy_loop,
                          "numpy_reference": lambda s: time_python_loop(s, numpy=True)}
FLIGHT_S = 800.0  # paper-case2


def reference_flights(seconds: float, repeats: int = 2, timers: Optional[dict] = None) -> dict:
    """Each reference's 800-s flight time, s (best of ``repeats`` flights of ``seconds``, scaled linearly)."""
    out = {}
    for name, timer in (timers or REFERENCE_TIMERS).items():
        best = min(timer(seconds)["wall_time_s"] for _ in range(max(1, repeats)))
        out[name] = best * FLIGHT_S / seconds
    return out


def whole_process_s(repeats: int = 3) -> float:
    """Best wall time of ``hsv simulate --nominal --no-plots`` as a fresh process (bytecode cache on), s."""
    folder = Path(os.environ.get("TMPDIR", "/tmp"))
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
           "PYTHONPYCACHEPREFIX": str(folder / "hsv-bench-pycache")}
    cmd = [sys.executable, "-m", "hsv_casadi.cli", "simulate", "--nominal", "--no-plots", "--quiet", "--out",
           str(folder / "hsv-bench-simulate")]
    subprocess.run(cmd, check=True, capture_output=True, env=env)  # warm: compiled code, memos, .pyc files
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        best = min(best, time.perf_counter() - t0)
    return best


def campaign_s(runs: int, workers: int) -> float:
    """Wall time of a ``runs``-run paper-case2 campaign on ``workers`` local workers, s."""
    from sims.campaign import CampaignSpec, run_campaign  # noqa: PLC0415 - only when a campaign is timed

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_campaign(CampaignSpec(runs=runs, seed=1), tmp, workers=workers, progress=False, plots=False)
        return time.perf_counter() - t0


def interleaved_ratios(rounds: int, campaign_runs: int = 0, campaign_workers: int = 2, reference_s: float = 2.0,
                       process: Callable[[], float] = whole_process_s,
                       campaign: Callable[[int, int], float] = campaign_s,
                       references: Callable[[float], dict] = reference_flights) -> dict:
    """Rounds of reference, target, reference; the ratios per round, their median, and the verdict.

    Parameters
    ----------
    rounds : int
        Rounds (>= 1).
    campaign_runs : int
        Runs of the timed campaign (0: the whole process only).
    campaign_workers : int
        Its workers.
    reference_s : float
        Simulated seconds of each reference flight (scaled to 800 s).
    process, campaign, references :
        The timers (replaceable for tests).
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    rows = []
    for k in range(rounds):
        before = references(reference_s)
        row = {"round": k, "whole_process_s": process()}
        if campaign_runs > 0:
            row["campaign_s"] = campaign(campaign_runs, campaign_workers)
        after = references(reference_s)
        row["reference_800s_flight_s"] = {n: (before[n] + after[n]) / 2 for n in before}
        row["reference_spread"] = {n: max(before[n], after[n]) / min(before[n], after[n]) for n in before}
        row["ratios"] = {n: {"whole_process": ref / row["whole_process_s"],
                             **({"campaign": ref * campaign_runs / row["campaign_s"]} if campaign_runs > 0 else {})}
                         for n, ref in row["reference_800s_flight_s"].items()}
        rows.append(row)
    summary = {}
    for name in rows[0]["ratios"]:
        summary[name] = {}
        for target, threshold in TARGETS.items():
            values = [r["ratios"][name][target] for r in rows if target in r["ratios"][name]]
            if values:
                median = statistics.median(values)
                summary[name][target] = {"median": median, "min": min(values), "max": max(values),
                                         "target": threshold, "met": median >= threshold}
    return {"rounds": rows, "summary": summary, "campaign_runs": campaign_runs, "campaign_workers": campaign_workers,
            "load_average_after": os.getloadavg()}


def print_acceptance(result: dict, names: dict) -> None:
    """The rounds and the verdict, one line each (``names``: reference key -> what it is)."""
    for r in result["rounds"]:
        refs = ", ".join(f"{names.get(n, n)} {v:.0f} s" for n, v in r["reference_800s_flight_s"].items())
        camp = f", campaign {r['campaign_s']:.1f} s" if "campaign_s" in r else ""
        ratios = "; ".join(f"{names.get(n, n)}: " + ", ".join(f"{t} {v:.0f}x" for t, v in rs.items())
                           for n, rs in r["ratios"].items())
        print(f"  round {r['round']}: references {refs}; whole process {r['whole_process_s']:.3f} s{camp} -> {ratios}")
    for name, targets in result["summary"].items():
        for target, s in targets.items():
            print(f"  acceptance, {target} vs the {names.get(name, name)}: median {s['median']:.0f}x "
                  f"(rounds {s['min']:.0f}-{s['max']:.0f}x), target {s['target']:.0f}x -> "
                  f"{'met' if s['met'] else 'NOT met'}")
