"""The campaign table: ``runs.csv`` (one row per run), its schema ``runs.schema.json`` and ``runs.parquet``.

One row per run, in campaign order: its identity (id, kind, seed or corner), status and message, the mean,
minimum and maximum of each uncertain multiplier over the run, every scalar of the summary
(:data:`~sims.campaign.spec.SCALAR_FIELDS`: the same numbers the percentiles are taken of, so equal to the
campaign file's), the saturation counts and allocator fallbacks summed over the scenario's kappa runs, the
run's wall time (from ``timing.json``, empty when unknown) and its reproduce command.

The columns are defined once (:func:`table_fields`, built from ``SCALAR_FIELDS``, the parameter registry and
:data:`~sims.campaign.spec.EFFECTORS`); the schema file is that list, in the style of a Frictionless Table
Schema (``name``, ``type``, ``unit``, ``description`` per field; ``unit`` ``"-"`` marks a column that is not a
quantity, ``"1"`` a dimensionless number).  A missing value is an empty cell (NaN of a diverged or invalid run
included).  Numbers are written with ``repr`` (they read back to the very same double); strings go through
:func:`~sims.campaign.aggregate.printable` with tabs and line ends escaped too, so a cell never carries a
control character.  ``runs.parquet`` is written when pandas and pyarrow are installed (``pip install
-e '.[analysis]'``).  The campaign's own files are not touched.
"""
from __future__ import annotations

import csv
import io
import json
import math
import numbers
from pathlib import Path
from typing import Optional

import numpy as np

from hsv_casadi.core.output_folder import write_file
from hsv_casadi.core.uncertain import UNCERTAIN_PARAMETERS

from .aggregate import printable, run_scalars
from .spec import EFFECTORS, SCALAR_FIELDS, CampaignError, parse_run_id
from .storage import Campaign

TABLE_FILE = "runs.csv"
SCHEMA_FILE = "runs.schema.json"
PARQUET_FILE = "runs.parquet"
#: Runs whose uncertainty is sampled together for the multiplier statistics (memory: ~30 MB for 800 s runs).
_SAMPLE_BATCH = 100


def _field(name, type_, unit, description) -> dict:
    return {"name": name, "type": type_, "unit": unit, "description": description}


def table_fields(parameters) -> list:
    """The columns of the table of a campaign whose runs have the uncertain ``parameters`` (registry names).

    Each is ``{"name", "type", "unit", "description"}``; ``type`` is a Table Schema type (``string``,
    ``integer``, ``number``).

    Parameters
    ----------
    parameters : sequence of str
        The campaign's parameter set (``spec.options(...).uncertainty.parameters``).
    """
    fields = [_field("id", "string", "-", "run id: seed-SSSSS (random realization) or corner-KK (box corner)"),
              _field("kind", "string", "-", "seed (random realization) or corner (constant corner of the box)"),
              _field("seed", "integer", "-", "seed of the random realization (empty for a corner)"),
              _field("corner", "integer", "-", "index of the corner of the uncertainty box (empty for a realization)"),
              _field("status", "string", "-", "ok, diverged, or invalid (a stored record whose metrics failed "
                     "validation); only ok runs carry scalars"),
              _field("message", "string", "-", "why the run diverged or is invalid (empty if ok)"),
              _field("diverged_at_s", "number", "s", "simulated time of the first bad step (empty unless diverged)")]
    for name in parameters:
        q = UNCERTAIN_PARAMETERS[name]
        for stat, what in (("mean", "mean"), ("min", "minimum"), ("max", "maximum")):
            fields.append(_field(f"{name}_{stat}", "number", "1",
                                 f"{what} of the {q.description} ({q.term}) over the run, on the realization's "
                                 "sampling grid for 0 <= t <= duration"))
    for name, (unit, description) in SCALAR_FIELDS.items():
        fields.append(_field(name, "number", unit, f"{description} (empty unless ok)"))
    for e in EFFECTORS:
        fields.append(_field(f"saturated_{e}_samples", "integer", "samples",
                             f"controller steps with the {e} at a limit, summed over the kappa runs"))
    fields.append(_field("allocator_fallbacks", "integer", "count",
                         "steps where the QP allocator fell back to the closed form, summed over the kappa runs"))
    fields.append(_field("wall_time_s", "number", "s", "wall-clock time of the run (timing.json; empty if unknown)"))
    fields.append(_field("reproduce", "string", "-", "the hsv simulate command that reproduces the run"))
    return fields


def table_schema(parameters) -> dict:
    """The ``runs.schema.json`` document (Frictionless Table Schema style) of :func:`table_fields`.

    Parameters
    ----------
    parameters : sequence of str
        The campaign's uncertain parameters (registry names).
    """
    return {"$comment": "hsv-casadi campaign table runs.csv; unit '-' marks a column that is not a quantity, "
                        "'1' a dimensionless number",
            "fields": table_fields(parameters), "missingValues": [""], "primaryKey": ["id"]}


def campaign_parameters(campaign: Campaign) -> tuple:
    """The uncertain parameters of the campaign's runs (registry names, in the model's order).

    Parameters
    ----------
    campaign : Campaign
        From :func:`~sims.campaign.storage.load_campaign`.
    """
    spec = campaign.spec
    return tuple(spec.options("seed", spec.seed).uncertainty.parameters)


def realization_statistics(t, values, parameters, duration: float) -> dict:
    """``{parameter: [mean, min, max]}`` of a run's multipliers ``values`` (n x parameters) sampled on ``t``,
    over 0 <= t <= ``duration``.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    values : array_like
        The multipliers, one column per parameter.
    parameters : sequence of str
        Their names.
    duration : float
        The run's simulated time, s.
    """
    v = np.asarray(values, dtype=float)[np.asarray(t, dtype=float) <= duration + 1e-9]
    return {n: list(_mean_min_max(v[:, j])) for j, n in enumerate(parameters)}


def _stored(saved, names) -> Optional[dict]:
    """The multiplier statistics a run file holds, if they are complete finite numbers; else None."""
    m = saved.get("multipliers") if isinstance(saved, dict) else None
    if not isinstance(m, dict):
        return None
    out = {}
    for n in names:
        v = m.get(n)
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, numbers.Real) and not isinstance(x, bool)
                                                            and math.isfinite(x) for x in v)):
            return None
        out[n] = tuple(float(x) for x in v)
    return out


def multiplier_statistics(campaign: Campaign, folder=None) -> dict:
    """``{run id: {parameter: (mean, min, max)}}`` of every run's multipliers over 0 <= t <= duration.

    From the run files in ``folder/runs`` where they hold them (written by the run); otherwise the
    realizations are sampled again (the same code and seeds as the runs, bit for bit; a corner's are its
    constant values): an older campaign costs ~10 ms a run of 800 s.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~sims.campaign.storage.load_campaign`.
    folder : path, optional
        The campaign folder (its ``runs/<id>.json``).
    """
    from sims.scenarios import clear_prefetched, prefetch_uncertainty, uncertainty_realization

    from .storage import load_run

    spec = campaign.spec
    duration = spec.effective_duration
    names = campaign_parameters(campaign)
    out = {}
    if folder is not None:
        for rid in campaign.ids:
            try:
                stored = _stored(load_run(folder, spec, rid), names)
            except CampaignError:  # a run file of another campaign: sample instead
                stored = None
            if stored is not None:
                out[rid] = stored
    ids = [rid for rid in campaign.ids if rid not in out]
    for i in range(0, len(ids), _SAMPLE_BATCH):
        chunk = ids[i:i + _SAMPLE_BATCH]
        options = [spec.options(*parse_run_id(rid, spec.n_corners)) for rid in chunk]
        prefetch_uncertainty(duration, [o for o in options if o.uncertainty_corner is None])
        try:
            for rid, o in zip(chunk, options):
                t, values = uncertainty_realization(duration, o)
                out[rid] = {n: tuple(v) for n, v in realization_statistics(t, values, names, duration).items()}
        finally:
            clear_prefetched()
    return out


def _mean_min_max(col: np.ndarray) -> tuple:
    """(mean, min, max) of ``col``; a constant column's mean is its value exactly (a corner's multiplier)."""
    mean = col[0] if col.size and (col == col[0]).all() else col.mean()
    return float(mean), float(col.min()), float(col.max())


def read_timing(folder) -> dict:
    """``{run id: wall time s}`` from ``folder/timing.json`` (written by the campaign); {} when absent or unusable.

    The file is data: only finite numbers >= 0 are taken.

    Parameters
    ----------
    folder : path
        The campaign folder.
    """
    try:
        doc = json.loads((Path(folder) / "timing.json").read_bytes())
        per_run = doc["per_run"]
        items = per_run.items()
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}
    out = {}
    for rid, t in items:
        v = t.get("elapsed_s") if isinstance(t, dict) else None
        if isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v >= 0:
            out[str(rid)] = float(v)
    return out


def _text(value) -> str:
    """A string cell: control characters, tabs and line ends shown as ``\\xNN``."""
    return printable(str(value)).replace("\t", "\\x09").replace("\n", "\\x0a")


def table_rows(campaign: Campaign, wall_times: Optional[dict] = None, folder=None) -> list:
    """The rows of the campaign table, one dict per run keyed by the :func:`table_fields` names.

    Values are str, int, float or None (missing); NaN scalars are None.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~sims.campaign.storage.load_campaign`.
    wall_times : dict, optional
        ``{run id: s}`` (:func:`read_timing`).
    folder : path, optional
        The campaign folder: the multiplier statistics its run files hold (:func:`multiplier_statistics`).
    """
    wall_times = wall_times or {}
    names = campaign_parameters(campaign)
    stats = multiplier_statistics(campaign, folder)
    rows = []
    for r in campaign.records:
        row = {"id": _text(r["id"]), "kind": r["kind"], "seed": r["seed"], "corner": r["corner"],
               "status": r["status"], "message": None if r.get("message") in (None, "") else _text(r["message"]),
               "diverged_at_s": r.get("diverged_at_s") if isinstance(r.get("diverged_at_s"), numbers.Real) else None}
        for n in names:
            mean, lo, hi = stats[r["id"]][n]
            row.update({f"{n}_mean": mean, f"{n}_min": lo, f"{n}_max": hi})
        for k, v in run_scalars(r).items():
            row[k] = None if not math.isfinite(v) else float(v)
        ok = r["status"] == "ok"
        for e in EFFECTORS:
            row[f"saturated_{e}_samples"] = sum(int(m.get(f"saturated_{e}_samples", 0)) for m in r["metrics"]) if ok else None
        row["allocator_fallbacks"] = sum(int(m.get("allocator_fallbacks", 0) or 0) for m in r["metrics"]) if ok else None
        row["wall_time_s"] = wall_times.get(r["id"])
        row["reproduce"] = _text(r["reproduce"])
        rows.append(row)
    return rows


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    return str(value)


def table_csv(fields: list, rows: list) -> str:
    """``runs.csv`` text: a header of the field names, then one line per row (RFC 4180 quoting, ``\\n`` ends).

    Parameters
    ----------
    fields : list of dict
        :func:`table_fields`.
    rows : list of dict
        :func:`table_rows`.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f["name"] for f in fields])
    for row in rows:
        w.writerow([_cell(row[f["name"]]) for f in fields])
    return buf.getvalue()


def table_frame(fields: list, rows: list):
    """The table as a pandas DataFrame with the schema's dtypes (integers nullable ``Int64``); needs pandas.

    Parameters
    ----------
    fields : list of dict
        :func:`table_fields`.
    rows : list of dict
        :func:`table_rows`.
    """
    import pandas as pd

    cols = {}
    for f in fields:
        values = [row[f["name"]] for row in rows]
        if f["type"] == "integer":
            cols[f["name"]] = pd.array(values, dtype="Int64")
        elif f["type"] == "number":
            cols[f["name"]] = np.array([math.nan if v is None else float(v) for v in values], dtype=float)
        else:
            cols[f["name"]] = np.array([math.nan if v is None else v for v in values], dtype=object)
    frame = pd.DataFrame(cols)
    _label(frame, fields)
    return frame


def _label(frame, fields: list) -> None:
    """The schema's units and descriptions as ``frame.attrs["units"]`` / ``["descriptions"]`` ({column: text})."""
    frame.attrs["units"] = {f["name"]: f.get("unit") for f in fields}
    frame.attrs["descriptions"] = {f["name"]: f.get("description") for f in fields}


def analysis_available() -> bool:
    """True when pandas and pyarrow import (the ``analysis`` extra)."""
    try:
        import pandas  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def write_table(campaign: Campaign, out_dir, wall_times: Optional[dict] = None, parquet: Optional[bool] = None) -> dict:
    """Write ``runs.csv``, ``runs.schema.json`` and (pandas + pyarrow installed) ``runs.parquet``; return their paths.

    Each file through :func:`hsv_casadi.core.output_folder.write_file` (atomic, never through a link).

    Parameters
    ----------
    campaign : Campaign
        From :func:`~sims.campaign.storage.load_campaign`.
    out_dir : path
        The campaign folder.
    wall_times : dict, optional
        ``{run id: s}``; default: read from ``out_dir/timing.json``.
    parquet : bool, optional
        Write ``runs.parquet`` (default: when the analysis extra is installed).
    """
    out = Path(out_dir)
    if wall_times is None:
        wall_times = read_timing(out)
    fields = table_fields(campaign_parameters(campaign))
    home = Path(campaign.path).parent if campaign.path is not None else out  # where its run files are
    rows = table_rows(campaign, wall_times, home if (home / "runs").is_dir() else None)
    paths = {"table": write_file(out / TABLE_FILE, table_csv(fields, rows), flag="campaign table"),
             "table_schema": write_file(out / SCHEMA_FILE, json.dumps(table_schema(campaign_parameters(campaign)),
                                                                      indent=1) + "\n", flag="campaign table")}
    if parquet if parquet is not None else analysis_available():
        buf = io.BytesIO()
        table_frame(fields, rows).to_parquet(buf, index=False)
        paths["table_parquet"] = write_file(out / PARQUET_FILE, buf.getvalue(), flag="campaign table")
    return paths


def read_table(folder):
    """The campaign table of ``folder`` as a pandas DataFrame with the schema's dtypes (needs pandas).

    Reads ``runs.csv`` with the types of ``runs.schema.json`` (both must be there).

    Parameters
    ----------
    folder : path
        The campaign folder.
    """
    import pandas as pd

    folder = Path(folder)
    try:
        schema = json.loads((folder / SCHEMA_FILE).read_bytes())
        fields = schema["fields"]
        dtypes = {f["name"]: {"integer": "Int64", "number": "float64"}.get(f["type"], object) for f in fields}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CampaignError(f"{folder / SCHEMA_FILE}: not a campaign table schema ({err})") from None
    try:
        frame = pd.read_csv(folder / TABLE_FILE, dtype=dtypes, keep_default_na=False, na_values=[""])
    except (OSError, ValueError) as err:
        raise CampaignError(f"{folder / TABLE_FILE}: not a campaign table ({err})") from None
    if list(frame.columns) != [f["name"] for f in fields]:
        raise CampaignError(f"{folder / TABLE_FILE}: its columns differ from {folder / SCHEMA_FILE}'s fields")
    _label(frame, fields)
    return frame
