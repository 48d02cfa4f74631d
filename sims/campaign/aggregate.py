"""Campaign statistics: record validation, per-run scalars, percentiles, counts, failing runs, the summary table."""
from __future__ import annotations

import math
import numbers
import re
from typing import Optional

import numpy as np

from .spec import EFFECTORS, PERCENTILES, SCALARS, CampaignError, check_thresholds, parse_run_id

#: Metrics every kappa run of an "ok" record must carry as finite numbers (the inputs of :func:`run_scalars`).
REQUIRED_METRICS = ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "gamma_error_pct_of_step",
                    "rms_gamma_error_deg", "rms_V_error_mps", "delta_e_min_deg", "delta_e_max_deg", "phi_min_deg",
                    "phi_max_deg", "beta_c_max")
#: Counters that may be absent (then 0) but, when present, must be finite numbers >= 0.
OPTIONAL_COUNTS = tuple(f"saturated_{e}_samples" for e in EFFECTORS) + ("allocator_fallbacks",)
#: Statuses a stored record may carry: "invalid" marks an "ok" record whose metrics failed validation.
STATUSES = ("ok", "diverged", "invalid")


def _metric_problem(m, i: int) -> Optional[str]:
    if not isinstance(m, dict):
        return f"metrics of kappa run {i + 1} are not a mapping"
    for k in REQUIRED_METRICS:
        v = m.get(k)
        if k not in m:
            return f"metric {k} of kappa run {i + 1} is missing"
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            return f"metric {k} of kappa run {i + 1} is not a number ({v!r})"
        if not math.isfinite(v):
            return f"metric {k} of kappa run {i + 1} is {v!r}"
    for k in OPTIONAL_COUNTS:
        v = m.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0):
            return f"metric {k} of kappa run {i + 1} is not a count ({v!r})"
    return None


def validate_record(record) -> dict:
    """A run record checked for use in the statistics: returned as is, or as a copy marked ``"invalid"``.

    An "ok" record whose metrics are empty, missing a :data:`REQUIRED_METRICS` entry, or hold
    a NaN, an infinity or a non-number becomes ``status = "invalid"`` with the reason in
    ``message``: it then counts as a failed run (listed with its seed and reproduce command),
    never silently as a good one and never dropped.  A record without its identity (id,
    kind, status, reproduce) cannot be attributed to a run and raises :class:`CampaignError`.

    Parameters
    ----------
    record : dict
        A run record (:func:`sims.campaign.run.run_one` output or stored).
    """
    if not isinstance(record, dict):
        raise CampaignError(f"run record is not a mapping ({type(record).__name__})")
    kind, number = parse_run_id(record.get("id"), None)  # the form; the campaign's spec bounds the corners
    if record.get("kind") != kind or record.get(kind) != number or not isinstance(record.get("reproduce"), str):
        raise CampaignError(f"run record {record.get('id')!r} has an inconsistent kind, seed/corner or reproduce field")
    if record.get("status") not in STATUSES:
        raise CampaignError(f"run record {record['id']} has status {record.get('status')!r}; expected one of "
                            f"{', '.join(STATUSES)}")
    if record["status"] != "ok":
        return record
    metrics = record.get("metrics")
    if not isinstance(metrics, list) or not metrics:
        problem = "it has no metrics"
    else:
        problem = next((p for p in (_metric_problem(m, i) for i, m in enumerate(metrics)) if p), None)
    if problem is None:
        return record
    return {**record, "status": "invalid", "message": f"invalid run record: {problem}"}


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
    """The :data:`SCALARS` of one run record: worst value over its kappa runs (NaN unless it finished and is valid).

    Parameters
    ----------
    record : dict
        A run record (:func:`sims.campaign.run.run_one` output or ``Campaign.records`` entry).
    """
    out = {k: math.nan for k in SCALARS}
    record = validate_record(record)
    if record["status"] != "ok":
        return out
    ms = record["metrics"]
    for k in ("max_abs_gamma_error_deg", "max_abs_V_error_mps", "gamma_error_pct_of_step", "rms_gamma_error_deg",
              "rms_V_error_mps"):
        out[k] = max(float(m[k]) for m in ms)
    out["max_abs_delta_e_deg"] = max(max(abs(m["delta_e_min_deg"]), abs(m["delta_e_max_deg"])) for m in ms)
    out["max_abs_phi_deg"] = max(max(abs(m["phi_min_deg"]), abs(m["phi_max_deg"])) for m in ms)
    out["max_beta_c"] = max(float(m["beta_c_max"]) for m in ms)
    return out


def aggregate(records: list, thresholds: Optional[dict] = None) -> dict:
    """Campaign statistics from run records (in campaign order).

    Percentiles (:func:`percentiles`) of every :data:`SCALARS` entry over the runs that finished
    with valid metrics, for the random realizations, the corners and all runs; counts of
    divergence, invalid records (:func:`validate_record`) and failed runs; saturation (runs with
    any saturated sample and total samples, per effector) and allocator fallbacks (metric
    ``allocator_fallbacks``, 0 where absent); the worst run of each error; and the failing runs
    (diverged, invalid, or above a threshold) with their seed/corner and reproduce command.

    Parameters
    ----------
    records : list of dict
        Run records.
    thresholds : dict, optional
        ``{scalar name: limit}``; a run whose :func:`run_scalars` value exceeds a limit fails.
    """
    th = check_thresholds(thresholds)
    records = [validate_record(r) for r in records]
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
    invalid = [r for r in records if r["status"] == "invalid"]
    return {
        "runs": len(records), "random_runs": sum(groups["random"]), "corner_runs": sum(groups["corners"]),
        "ok": len(ok), "diverged": {"count": len(diverged), "random": sum(r["kind"] == "seed" for r in diverged),
                                    "corners": sum(r["kind"] == "corner" for r in diverged)},
        "invalid": {"count": len(invalid), "ids": [r["id"] for r in invalid]},
        "failed": len(failing),
        "percentiles": stats, "worst": worst,
        "saturation": {**sat, "runs_any": any_sat},
        "allocator_fallbacks": {"runs": sum(1 for f in fallbacks if f > 0), "total": int(sum(fallbacks))},
        "thresholds": th, "failing_runs": failing,
    }


def format_summary(campaign, max_failing: int = 20) -> str:
    """A readable summary table of a campaign (percentiles, counts, failing runs).

    Parameters
    ----------
    campaign : Campaign
        From :func:`sims.campaign.load_campaign`.
    max_failing : int
        List at most this many failing runs (the rest are counted).
    """
    a, s = campaign.aggregates, campaign.spec
    seeds = f"seeds {s.seed}..{s.seed + s.runs - 1}" if s.runs else "no random runs"
    lines = [f"Monte Carlo campaign {s.scenario}: {s.runs} random realizations ({seeds})"
             + (f" + {s.n_corners} Table 1 corners" if s.corners else "")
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
    if campaign.abs_gamma_error_deg.size and not np.isfinite(campaign.abs_gamma_error_deg).any():
        lines.append("  envelope: no finite sample in any run (every run's error is NaN)")
    if a["invalid"]["count"]:
        lines.append(f"  invalid run records (NaN, missing or non-numeric metrics; not in the percentiles): "
                     f"{a['invalid']['count']}")
    sat = a["saturation"]
    lines.append("  saturated: " + ", ".join(f"{e} {sat[e]['runs']} runs ({sat[e]['samples']} samples)" for e in EFFECTORS)
                 + f"; any effector: {sat['runs_any']} runs")
    fb = a["allocator_fallbacks"]
    lines.append(f"  allocator fallbacks: {fb['total']} in {fb['runs']} runs")
    for k, w in a["worst"].items():
        lines.append(f"  worst {k}: {w['value']:.4g} in {w['id']}  ({w['reproduce']})")
    if a["thresholds"]:
        lines.append("  thresholds: " + ", ".join(f"{k} <= {v:g}" for k, v in a["thresholds"].items()))
    lines.append(f"  failing runs: {len(a['failing_runs'])} of {a['runs']}")
    for f in a["failing_runs"][:max_failing]:
        who = f"seed {f['seed']}" if f["kind"] == "seed" else f"corner {f['corner']}"
        lines.append(f"    {f['id']} ({who}): {'; '.join(f['reasons'])}")
        lines.append(f"      reproduce: {f['reproduce']}")
    if len(a["failing_runs"]) > max_failing:
        lines.append(f"    ... and {len(a['failing_runs']) - max_failing} more (all are in the aggregate JSON, --json)")
    return "\n".join(printable(line) for line in lines)


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def printable(text: str) -> str:
    """``text`` with control characters (terminal escapes included) shown as ``\\xNN``: strings read from
    a campaign file (ids, reproduce commands, messages) are data, never instructions to a terminal."""
    return _CONTROL.sub(lambda m: f"\\x{ord(m.group()):02x}", text)
