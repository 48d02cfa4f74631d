"""The acceptance speed-up ratios, measured interleaved: reference loop, target, reference loop, in rounds (``hsv bench --acceptance-rounds``).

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
from typing import Callable, Optional

from .timing import best_process, best_reference, bytecode_env, simulate_command, time_campaign

#: The acceptance targets: whole process and 100-run campaign (2 workers) against the plain NumPy loop.
TARGETS = {"whole_process": 200.0, "campaign": 700.0}
#: The loops the ratios are quoted against: the two NumPy ones of :data:`.timing.REFERENCE_LOOPS`.
JUDGED_BY = ("numpy_handwritten_reference", "numpy_reference")
FLIGHT_S = 800.0  # paper-case2


def reference_flights(seconds: float, repeats: int = 2, timers: Optional[dict] = None) -> dict:
    """Each reference's 800-s flight time, s (best of ``repeats`` flights of ``seconds``, scaled linearly).

    ``timers`` (name -> timer, for tests) replaces the loops of :data:`JUDGED_BY`.
    """
    if timers is None:
        best = {name: best_reference(name, seconds, repeats) for name in JUDGED_BY}
    else:
        best = {name: min((timer(seconds) for _ in range(max(1, repeats))), key=lambda r: r["wall_time_s"])
                for name, timer in timers.items()}
    return {name: r["wall_time_s"] * FLIGHT_S / seconds for name, r in best.items()}


def whole_process_s(repeats: int = 3) -> float:
    """Best wall time of ``hsv simulate --nominal --no-plots`` as a fresh process (bytecode cache on), s."""
    cmd, env = simulate_command(nominal=True), bytecode_env()
    subprocess.run(cmd, check=True, capture_output=True, env=env)  # warm: compiled code, memos, .pyc files
    return best_process(cmd, repeats, env=env)["wall_time_s"]


def campaign_s(runs: int, workers: int) -> float:
    """Wall time of a ``runs``-run paper-case2 campaign on ``workers`` local workers, s."""
    return time_campaign(runs, workers)["wall_time_s"]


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
