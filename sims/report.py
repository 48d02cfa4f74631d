"""``hsv report``: one self-contained HTML page of a run or a campaign (figures inline as SVG, no network).

The page (template ``sims/templates/report.html.j2``, Jinja2 with HTML escaping) holds the study (the
values that differ from the paper's study first, then all of them), the versions and host, the summary
table, the figures and, for a campaign, the envelope and histograms (with the paper's 3.5 % line), the
worst runs with their reproduce commands, and every failed, diverged or invalid run.  It fetches
nothing: a Content-Security-Policy of ``default-src 'none'`` (inline styles only), every figure an
inline ``<svg>`` without external references, and no ``http(s)`` address anywhere in the file.

Strings read from results files (ids, messages, reproduce commands, study text) are data: escaped for
HTML and with control characters shown as ``\\xNN`` (:func:`sims.campaign.aggregate.printable`).
"""
from __future__ import annotations

import datetime
import io
import json
import math
import os
import platform
import re
from pathlib import Path
from typing import Optional

import numpy as np

from hsv_casadi.core.errors import ResultsError
from hsv_casadi.core.output_folder import write_owned_file

from .campaign.aggregate import printable
from .campaign.spec import EFFECTORS, PAPER_GAMMA_PCT, SCALAR_FIELDS, CampaignError
from .results import is_campaign_folder, is_run_folder, read_histories, read_metrics

REPORT_FILE = "report.html"
#: Worst runs listed by the campaign report.
N_WORST = 10
#: Points per plotted line (min/max pairs of equal buckets: every peak kept); keeps the page small.
_PLOT_POINTS = 1500
CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"


# ------------------------------------------------------------------------------------------------ figures
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _decimate(t: np.ndarray, y: np.ndarray, points: int = _PLOT_POINTS):
    """(t, y) reduced to the min and max of ``points // 2`` equal buckets, in time order (peaks kept)."""
    n = t.size
    if n <= points:
        return t, y
    buckets = points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    idx = []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        if not seg.size:
            continue
        finite = np.isfinite(seg)
        if not finite.any():
            idx.append(a)
            continue
        lo = a + int(np.nanargmin(seg))
        hi = a + int(np.nanargmax(seg))
        idx.extend(sorted((lo, hi)))
    idx = np.array(idx)
    return t[idx], y[idx]


_SVG_ID = re.compile(r'id="([^"]+)"')


def svg_markup(fig, key: str) -> str:
    """``fig`` as an inline ``<svg>`` element: no XML prolog, metadata or namespace addresses, ids prefixed
    with ``key`` (several figures on one page), text kept as text.  The figure is closed."""
    plt = _plt()
    buf = io.BytesIO()
    with plt.rc_context({"svg.fonttype": "none", "svg.hashsalt": f"hsv-{key}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    plt.close(fig)
    text = buf.getvalue().decode("utf-8")
    text = text[text.index("<svg"):]
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)
    text = re.sub(r'\s+xmlns(:\w+)?="[^"]*"', "", text)
    ids = set(_SVG_ID.findall(text))
    for i in sorted(ids, key=len, reverse=True):
        text = text.replace(f'id="{i}"', f'id="{key}-{i}"').replace(f"#{i})", f"#{key}-{i})") \
                   .replace(f'href="#{i}"', f'href="#{key}-{i}"')
    text = re.sub(r'<svg ', f'<svg role="img" aria-label="{key}" ', text, count=1)
    return text


def _run_figures(labels, runs, parameters=()) -> list:
    plt = _plt()
    deg = 180 / math.pi
    figs = []
    panels = (("Tracking errors", (("V_error", 1.0, "V − V_r [m/s]"), ("gamma_error", deg, "γ − γ_r [deg]"))),
              ("References and responses", (("V", 1.0, "V [m/s]", "V_r"), ("gamma", deg, "γ [deg]", "gamma_r"))),
              ("Effectors", (("delta_e", deg, "δ_e [deg]"), ("phi", deg, "φ [deg]"), ("beta_c", 1.0, "β_c [-]"))))
    for title, rows in panels:
        fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.9 * len(rows) + 0.6), sharex=True,
                                 constrained_layout=True)
        for ax, row in zip(np.atleast_1d(axes), rows):
            key, scale, ylabel = row[:3]
            for label, run in zip(labels, runs):
                if key not in run:
                    continue
                t, y = _decimate(run["t"], run[key] * scale)
                ax.plot(t, y, lw=1.0, label=label)
                if len(row) > 3 and row[3] in run:
                    t, y = _decimate(run["t"], run[row[3]] * scale)
                    ax.plot(t, y, lw=0.8, ls="--", color="k", label=f"{row[3]}" if label == labels[0] else None)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[-1].set_xlabel("time [s]")
        np.atleast_1d(axes)[0].legend(fontsize=7, loc="best")
        fig.suptitle(title, fontsize=11)
        figs.append((title, fig))
    keys = [k for k in runs[0] if re.fullmatch(r"p\d+", k)]
    if keys:  # one realization shared by the runs: the first run's
        fig, ax = plt.subplots(figsize=(8, 2.8), constrained_layout=True)
        for j, k in enumerate(keys):
            t, y = _decimate(runs[0]["t"], runs[0][k])
            ax.plot(t, y, lw=0.9, label=parameters[j] if j < len(parameters) else k)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("multiplier [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="best")
        fig.suptitle("Uncertainty multipliers", fontsize=11)
        figs.append(("Uncertainty multipliers (1 = nominal)", fig))
    return figs


def _campaign_figures(campaign) -> list:
    from .campaign.figures import campaign_figures
    plt = _plt()
    figs = campaign_figures(campaign)
    out = [("Tracking-error envelope (1-s maxima; median and 5–95 % band)", figs["envelope"]),
           ("Peak tracking errors", figs["error_histograms"])]
    pct = campaign.scalar("gamma_error_pct_of_step")
    fig, ax = plt.subplots(figsize=(8, 3.2), constrained_layout=True)
    finite = pct[np.isfinite(pct)]
    if finite.size:
        edges = np.histogram_bin_edges(np.r_[finite, PAPER_GAMMA_PCT], bins=min(40, max(8, int(math.sqrt(finite.size)) * 2)))
        corner = campaign.is_corner
        for label, mask, color in (("random realizations", ~corner, "C0"), ("Table 1 corners", corner, "C1")):
            v = pct[mask & np.isfinite(pct)]
            if v.size:
                ax.hist(v, bins=edges, alpha=0.6, color=color, label=f"{label} ({v.size})")
    else:
        ax.text(0.5, 0.5, "no run finished", transform=ax.transAxes, ha="center")
    ax.axvline(PAPER_GAMMA_PCT, color="C3", lw=1.5, ls="--", label=f"paper: {PAPER_GAMMA_PCT:g} % of the step")
    ax.set_xlabel("peak |γ − γ_r| over the largest γ step [%]")
    ax.set_ylabel("runs [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out.append(("Flight-path error against the paper's 3.5 % reading", fig))
    return out


# ------------------------------------------------------------------------------------------------ content
def _text(value) -> str:
    return printable(str(value))


def _fmt(value, spec: str = ".6g") -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return "NaN" if isinstance(value, float) and math.isnan(value) else format(value, spec)
    return _text(value)


def _flat(doc, prefix: str = "") -> dict:
    out = {}
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.update(_flat(v, f"{prefix}{k}."))
    elif isinstance(doc, list) and doc and all(isinstance(v, dict) for v in doc):
        for i, v in enumerate(doc):
            out.update(_flat(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = doc
    return out


def study_rows(study) -> dict:
    """``{"differ": [...], "all": [...]}`` rows ``(key, value, paper's value)`` of ``study`` against the paper's.

    The paper's study is the shipped study of the same scenario name, else ``paper-case2``.

    Parameters
    ----------
    study : sims.study.Study
        The study of the run or campaign.
    """
    from .scenario_files import shipped_study_names
    from .study import Study

    name = study.scenario.name if study.scenario.name in shipped_study_names() else "paper-case2"
    paper = _flat(Study.from_scenario(name).document())
    mine = _flat(study.document())
    rows = []
    for k in sorted(set(mine) | set(paper), key=lambda k: (k.split(".")[0], k)):
        a, b = mine.get(k), paper.get(k)
        rows.append({"key": k, "value": _show(a), "paper": _show(b), "differs": a != b})
    return {"reference": name, "differ": [r for r in rows if r["differs"]], "all": rows}


def _show(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return _text(v)


def environment() -> list:
    """(name, value) rows: the versions of hsv-casadi and its main packages, Python, the host and the time."""
    import casadi
    import matplotlib

    import hsv_casadi
    try:
        version = hsv_casadi.__version__
    except Exception:  # pragma: no cover - not installed
        version = "unknown"
    return [("hsv-casadi", version), ("CasADi", casadi.__version__), ("NumPy", np.__version__),
            ("Matplotlib", matplotlib.__version__), ("Python", platform.python_version()),
            ("host", f"{platform.node()} ({platform.platform()}, {os.cpu_count()} CPUs)"),
            ("written", datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"))]


RUN_COLUMNS = (("max_abs_V_error_mps", "max |V − V_r|", "m/s"), ("max_abs_gamma_error_deg", "max |γ − γ_r|", "deg"),
               ("gamma_error_pct_of_step", "max |γ − γ_r| / step", "%"), ("rms_V_error_mps", "RMS V − V_r", "m/s"),
               ("rms_gamma_error_deg", "RMS γ − γ_r", "deg"), ("delta_e_min_deg", "δ_e min", "deg"),
               ("delta_e_max_deg", "δ_e max", "deg"), ("phi_min_deg", "φ min", "deg"), ("phi_max_deg", "φ max", "deg"),
               ("beta_c_max", "β_c max", "-"), ("saturated_elevator_samples", "elevator saturated", "steps"),
               ("saturated_nozzle_samples", "nozzle saturated", "steps"),
               ("saturated_throttle_samples", "throttle saturated", "steps"), ("wall_time_s", "wall time", "s"))


def _run_context(folder: Path) -> dict:
    from .study import Study

    metrics = read_metrics(folder)
    labels, runs = read_histories(folder)
    study = None
    if (folder / "study.toml").is_file():
        try:
            study = Study.from_text((folder / "study.toml").read_text(encoding="utf-8"), str(folder / "study.toml"))
        except (ValueError, OSError, KeyError, TypeError):
            study = None
    rows = []
    for m in metrics["runs"]:
        cells = [{"key": k, "text": _fmt(m.get(k)), "value": json.dumps(m.get(k))} for k, _, _ in RUN_COLUMNS]
        rows.append({"label": _text(m.get("label", "")), "status": _text(m.get("status", "ok")), "cells": cells,
                     "message": _text(m["diverged"]) if isinstance(m.get("diverged"), str) else None})
    description = [(k, _fmt(metrics.get(k))) for k in ("scenario", "description", "seed", "nominal",
                                                        "uncertainty_corner", "controller", "allocator", "backend",
                                                        "duration_s", "controller_dt_s", "study_sha256")
                   if k in metrics]
    parameters = tuple(study.options.uncertainty.parameters) if study is not None else ()
    figures = [{"title": t, "svg": svg_markup(f, f"fig{i}")}
               for i, (t, f) in enumerate(_run_figures(labels, runs, parameters))]
    failed = [r for r in rows if r["status"] != "ok"]
    return {"kind": "run", "title": f"{_text(metrics.get('scenario', folder.name))}: {len(rows)} run(s)",
            "folder": _text(folder.name), "description": description, "columns": RUN_COLUMNS, "rows": rows,
            "figures": figures, "failed": failed, "study": study_rows(study) if study is not None else None,
            "reproduce": f"hsv simulate --study {folder.name}/study.toml" if study is not None else None}


def worst_runs(campaign, n: int = N_WORST, key: str = "max_abs_gamma_error_deg") -> list:
    """The ``n`` runs with the largest ``key`` (finished, valid runs; ties in campaign order), worst first.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    n : int
        How many.
    key : str
        A :data:`~sims.campaign.spec.SCALAR_FIELDS` name.
    """
    values = [(s[key], i) for i, s in enumerate(campaign.run_scalars())]
    finite = [(v, i) for v, i in values if math.isfinite(v)]
    finite.sort(key=lambda vi: (-vi[0], vi[1]))
    return [campaign.records[i] for _, i in finite[:n]]


def _campaign_context(folder: Path) -> dict:
    from . import campaign as mc
    from .study import Study

    try:
        campaign = mc.load_campaign(folder / "campaign.npz")
    except CampaignError as err:
        raise ResultsError(str(err)) from None
    spec, a = campaign.spec, campaign.aggregates
    study = spec.study if spec.study is not None else Study(spec.scenario_object(), spec.options("seed", spec.seed))
    groups = [g for g in ("random", "corners", "all") if g in a["percentiles"][mc.SCALARS[0]]]
    if len(groups) == 2:
        groups = groups[:1]
    percentile_rows = []
    for name, (unit, description) in SCALAR_FIELDS.items():
        for g in groups:
            st = a["percentiles"][name][g]
            percentile_rows.append({"name": name, "unit": unit, "group": g, "n": st["n"],
                                    "cells": [_fmt(st[k], ".4g") for k in ("p5", "p50", "p95", "max")]})
    worst = []
    scalars = {r["id"]: s for r, s in zip(campaign.records, campaign.run_scalars())}
    for r in worst_runs(campaign):
        s = scalars[r["id"]]
        worst.append({"id": _text(r["id"]), "gamma": _fmt(s["max_abs_gamma_error_deg"]),
                      "pct": _fmt(s["gamma_error_pct_of_step"], ".4g"), "V": _fmt(s["max_abs_V_error_mps"]),
                      "reproduce": _text(r["reproduce"])})
    failed = [{"id": _text(f["id"]), "status": _text(f["status"]), "reasons": "; ".join(_text(x) for x in f["reasons"]),
               "reproduce": _text(f["reproduce"])} for f in a["failing_runs"]]
    counts = [("runs", a["runs"]), ("random realizations", a["random_runs"]), ("Table 1 corners", a["corner_runs"]),
              ("finished with valid metrics", a["ok"]), ("diverged", a["diverged"]["count"]),
              ("invalid records", a["invalid"]["count"]), ("failed (diverged, invalid or over a threshold)", a["failed"]),
              ("above the paper's 3.5 % of the step",
               int(np.sum(campaign.scalar("gamma_error_pct_of_step") > PAPER_GAMMA_PCT)))]
    counts += [(f"runs with the {e} saturated", a["saturation"][e]["runs"]) for e in EFFECTORS]
    counts.append(("allocator fallbacks (runs)", a["allocator_fallbacks"]["runs"]))
    figures = [{"title": t, "svg": svg_markup(f, f"fig{i}")} for i, (t, f) in enumerate(_campaign_figures(campaign))]
    title = (f"{_text(spec.scenario)}: Monte Carlo campaign of {spec.runs} realizations"
             + (f" + {spec.n_corners} corners" if spec.corners else ""))
    return {"kind": "campaign", "title": title, "folder": _text(folder.name),
            "description": [("scenario", _text(spec.scenario)), ("seeds", f"{spec.seed} … {spec.seed + spec.runs - 1}"
                                                                 if spec.runs else "none"),
                            ("corners", "yes" if spec.corners else "no"), ("allocator", _text(spec.allocator)),
                            ("controller", _text(spec.controller_kind)),
                            ("duration per run", f"{spec.effective_duration:g} s"),
                            ("thresholds", ", ".join(f"{k} ≤ {v:g}" for k, v in a["thresholds"].items()) or "none")],
            "counts": counts, "percentiles": percentile_rows, "worst": worst, "failed": failed, "figures": figures,
            "study": study_rows(study)}


def report_html(results_dir) -> str:
    """The HTML report of a run folder or a campaign folder (see the module doc).

    Parameters
    ----------
    results_dir : path
        A folder written by ``hsv simulate`` or ``hsv montecarlo`` (or a campaign's ``campaign.npz``).
    """
    import jinja2

    p = Path(results_dir)
    if p.is_file() and p.name == "campaign.npz":
        p = p.parent
    if is_run_folder(p):
        context = _run_context(p)
    elif is_campaign_folder(p):
        context = _campaign_context(p)
    elif not p.exists():
        raise ResultsError(f"{p}: no such folder")
    else:
        raise ResultsError(f"{p} holds no results: no metrics.json with histories.npz (hsv simulate) and no "
                           "campaign.npz (hsv montecarlo)")
    env = jinja2.Environment(loader=jinja2.PackageLoader("sims", "templates"), autoescape=True,
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    html = env.get_template("report.html.j2").render(csp=CSP, environment=[(k, _text(v)) for k, v in environment()],
                                                      paper_pct=PAPER_GAMMA_PCT, **context)
    return html


def write_report(results_dir, out: Optional[str] = None) -> Path:
    """Write :func:`report_html` of ``results_dir`` to ``out`` (default ``results_dir/report.html``); return it.

    Through :func:`hsv_casadi.core.output_folder.write_owned_file` (atomic; a link at ``out`` is refused; in an
    earlier ``hsv simulate`` output the report is recorded in its manifest, and a file of the user's in the way is
    refused).

    Parameters
    ----------
    results_dir : path
        A run or campaign folder.
    out : path, optional
        The HTML file.
    """
    html = report_html(results_dir)
    base = Path(results_dir)
    target = Path(out) if out is not None else (base.parent if base.is_file() else base) / REPORT_FILE
    # Into an earlier output of hsv simulate: the report joins its manifest (a later run replaces it).
    return write_owned_file(target.parent, target.name, html, flag="--out")


__all__ = ["REPORT_FILE", "report_html", "study_rows", "worst_runs", "write_report", "svg_markup", "environment"]
