"""Results as labelled data: a run folder as an ``xarray.Dataset``, a campaign as a ``pandas.DataFrame``.

:func:`load` (also :func:`hsv_casadi.results.load`) reads what the commands wrote and changes
nothing: the NumPy/JSON/CSV files stay the reference, byte for byte.

* A run folder (``hsv simulate``: ``metrics.json`` + ``histories.npz``): a Dataset with
  coordinates ``run`` (the scenario's kappa-run labels) and ``time`` (s); one variable per logged
  signal (dims ``run, time``; a run stopped early is NaN after its last sample) with ``units`` and
  ``long_name`` attributes from :data:`sims.signals.SIGNALS`; the multipliers under their registry
  names (``histories.npz`` keeps ``p0``, ``p1``, ...: each variable names its key in
  ``histories_npz_key``); the run description of ``metrics.json`` and the study file
  (``study_toml``) as dataset attributes.  :func:`write_netcdf` writes it as ``histories.nc``.
* A campaign folder (``campaign.npz``) or its ``runs.csv``: the campaign table
  (:mod:`sims.campaign.table`), its units in ``frame.attrs["units"]``; a folder without a table
  gets it computed from ``campaign.npz`` (nothing is written).
* A ``histories.nc`` file: the Dataset again.

Needs the ``analysis`` extra (``pip install -e '.[analysis]'``: pandas, pyarrow, xarray, h5netcdf);
without it :class:`~hsv_casadi.core.errors.ResultsError` says so.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from hsv_casadi.core.errors import ResultsError
from hsv_casadi.core.output_folder import write_file
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, check_parameter_set

from .signals import dataset_name, signal_info

#: The labelled copy of ``histories.npz`` that ``hsv simulate --format netcdf`` writes.
NETCDF_FILE = "histories.nc"
RUN_FILES = ("metrics.json", "histories.npz")


def _require(*modules: str):
    import importlib
    try:
        return [importlib.import_module(m) for m in modules]
    except ImportError as err:
        raise ResultsError(f"{err.name} is not installed: labelled results need the analysis extra "
                           "(pip install -e '.[analysis]')") from None


def is_run_folder(path) -> bool:
    """True when ``path`` is a folder holding a run's ``metrics.json`` and ``histories.npz``.

    Parameters
    ----------
    path : path
        A folder.
    """
    p = Path(path)
    return p.is_dir() and all((p / f).is_file() for f in RUN_FILES)


def is_campaign_folder(path) -> bool:
    """True when ``path`` is a folder holding a ``campaign.npz``.

    Parameters
    ----------
    path : path
        A folder.
    """
    p = Path(path)
    return p.is_dir() and (p / "campaign.npz").is_file()


def read_metrics(folder) -> dict:
    """``metrics.json`` of run folder ``folder`` as a dict (refused, one line, if it is not one).

    Parameters
    ----------
    folder : path
        A run folder.
    """
    p = Path(folder) / "metrics.json"
    try:
        doc = json.loads(p.read_bytes())
    except OSError as err:
        raise ResultsError(f"cannot read {p}: {err.strerror or err}") from None
    except ValueError as err:
        raise ResultsError(f"{p} is not a run's metrics file: not JSON ({err})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list) or not doc["runs"] \
            or not all(isinstance(m, dict) for m in doc["runs"]):
        raise ResultsError(f"{p} is not a run's metrics file (no list of runs)")
    return doc


def read_histories(folder) -> tuple:
    """``(labels, [ {key: array} per kappa run ])`` of ``folder/histories.npz`` (never unpickled).

    Parameters
    ----------
    folder : path
        A run folder.
    """
    p = Path(folder) / "histories.npz"
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as err:
        raise ResultsError(f"{p} is not a run's histories file ({err})") from None
    labels = arrays.pop("labels", None)
    if labels is None or labels.ndim != 1:
        raise ResultsError(f"{p} is not a run's histories file (no labels)")
    runs = []
    for i in range(len(labels)):
        prefix = f"run{i}/"
        run = {k[len(prefix):]: np.asarray(v) for k, v in arrays.items() if k.startswith(prefix)}
        if "t" not in run or any(v.shape != run["t"].shape for v in run.values()):
            raise ResultsError(f"{p} is not a run's histories file (run {i} has no time or uneven signals)")
        runs.append(run)
    return [str(x) for x in labels], runs


def _parameters(metrics: dict, n: int) -> tuple:
    """The run's uncertain parameters: the study's, else the paper's (as many as histories.npz has p<j> keys)."""
    study = metrics.get("study_parameters")
    try:
        names = check_parameter_set(study) if study else PAPER_PARAMETERS
    except ValueError:
        names = PAPER_PARAMETERS
    return tuple(names) if len(names) == n else tuple(f"p{j}" for j in range(n))


def _attr(value):
    """A netCDF-storable attribute value, or None to leave it out."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (int, float, str)):
        return value
    if value is None:
        return None
    return json.dumps(value, sort_keys=True)


def run_dataset(folder):
    """The run folder ``folder`` as an ``xarray.Dataset`` (see the module doc).

    Parameters
    ----------
    folder : path
        A folder written by ``hsv simulate`` (``metrics.json``, ``histories.npz``).
    """
    (xr,) = _require("xarray")
    folder = Path(folder)
    metrics = read_metrics(folder)
    labels, runs = read_histories(folder)
    keys = [k for k in runs[0] if k != "t"]
    n_p = sum(1 for k in keys if k.startswith("p") and k[1:].isdigit())
    study_text = None
    if (folder / "study.toml").is_file():
        study_text = (folder / "study.toml").read_text(encoding="utf-8", errors="replace")
        try:
            from .study import Study
            metrics = {**metrics, "study_parameters": list(Study.from_text(study_text, "study.toml")
                                                             .options.uncertainty.parameters)}
        except (ValueError, KeyError, TypeError):
            pass
    names = _parameters(metrics, n_p)
    longest = max(runs, key=lambda r: r["t"].size)["t"]
    data = {}
    for key in keys:
        grid = np.full((len(runs), longest.size), np.nan)
        for i, run in enumerate(runs):
            grid[i, :run[key].size] = run[key]
        name = dataset_name(key, names)
        unit, long_name = signal_info(name)
        attrs = {"units": unit, "long_name": long_name}
        if name != key:
            attrs["histories_npz_key"] = key
        data[name] = (("run", "time"), grid, attrs)
    ds = xr.Dataset(data, coords={"run": labels, "time": ("time", np.asarray(longest, dtype=float),
                                                          {"units": "s", "long_name": "time"})})
    attrs = {k: _attr(v) for k, v in metrics.items() if k not in ("runs", "study_parameters")}
    attrs = {k: v for k, v in attrs.items() if v is not None}
    attrs["metrics_json"] = json.dumps(metrics["runs"], sort_keys=True)
    if study_text is not None:
        attrs["study_toml"] = study_text
    attrs["Conventions"] = "CF-1.8"
    attrs["source"] = "hsv-casadi hsv simulate; histories.npz is the reference copy"
    ds.attrs.update(attrs)
    return ds


def netcdf_bytes(dataset) -> bytes:
    """``dataset`` as netCDF-4 bytes (h5netcdf engine).

    Parameters
    ----------
    dataset : xarray.Dataset
        E.g. :func:`run_dataset`.
    """
    _require("h5netcdf", "h5py")
    return bytes(dataset.to_netcdf(engine="h5netcdf"))


def write_netcdf(folder, out=None) -> Path:
    """Write the :func:`run_dataset` of run folder ``folder`` as ``histories.nc`` (or ``out``); return the path.

    Through :func:`hsv_casadi.core.output_folder.write_file` (atomic, never through a link).

    Parameters
    ----------
    folder : path
        A run folder (the command passes its staging folder).
    out : path, optional
        Destination (default ``folder/histories.nc``).
    """
    target = Path(out) if out is not None else Path(folder) / NETCDF_FILE
    return write_file(target, netcdf_bytes(run_dataset(folder)))


def read_netcdf(path):
    """A ``histories.nc`` as an ``xarray.Dataset`` (loaded in memory, the file closed).

    Parameters
    ----------
    path : path
        The file.
    """
    xr, _, _ = _require("xarray", "h5netcdf", "h5py")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            return ds.load()
    except (OSError, ValueError) as err:
        raise ResultsError(f"{path} is not a netCDF results file ({err})") from None


def campaign_frame(path):
    """The campaign table of ``path`` (a campaign folder, its ``campaign.npz`` or its ``runs.csv``) as a DataFrame.

    Parameters
    ----------
    path : path
        A campaign folder or file.
    """
    _require("pandas")
    from . import campaign as mc

    p = Path(path)
    folder = p if p.is_dir() else p.parent
    try:
        if (folder / "runs.csv").is_file() and (folder / "runs.schema.json").is_file():
            return mc.read_table(folder)
        campaign = mc.load_campaign(folder / "campaign.npz")
        fields = mc.table_fields(mc.table.campaign_parameters(campaign))
        return mc.table.table_frame(fields, mc.table_rows(campaign, mc.read_timing(folder), folder))
    except mc.CampaignError as err:
        raise ResultsError(str(err)) from None


def load(path):
    """A run folder as an ``xarray.Dataset``, a campaign as a ``pandas.DataFrame`` (see the module doc).

    Parameters
    ----------
    path : path
        A run folder, a campaign folder, a ``campaign.npz``, a ``runs.csv`` or a ``histories.nc``.
    """
    p = Path(path)
    if p.is_dir():
        if is_run_folder(p):
            return run_dataset(p)
        if is_campaign_folder(p):
            return campaign_frame(p)
        raise ResultsError(f"{p} holds no results: no metrics.json with histories.npz (hsv simulate) and no "
                           "campaign.npz (hsv montecarlo)")
    if p.name == "campaign.npz" or p.name == "runs.csv":
        return campaign_frame(p)
    if p.suffix == ".nc":
        return read_netcdf(p)
    if not p.exists():
        raise ResultsError(f"{p}: no such file or folder")
    raise ResultsError(f"{p} is not a results folder or file (a run or campaign folder, campaign.npz, runs.csv "
                       "or histories.nc)")
