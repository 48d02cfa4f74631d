"""Campaign files: one JSON record per run (``runs/<id>.json``) and the aggregated ``campaign.npz``.

Both are written atomically (temporary name, then rename).  ``campaign.npz`` holds nothing that
depends on the executor, the number of workers, timing or interruption, and its zip container
is written with fixed member timestamps, so equal campaigns give equal bytes.  Loading it never
unpickles: the members are read with ``allow_pickle=False``.
"""
from __future__ import annotations

import base64
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from hsv_casadi.core.output_folder import OutputTargetError, check_output_target, check_path_text, make_folder, new_file
from hsv_casadi.core.validation import DURATION_RANGE

from .aggregate import aggregate, run_scalars, validate_record
from .spec import ENVELOPE_NAMES, ENVELOPE_WINDOW_S, CampaignError, CampaignSpec, check_thresholds

#: Format tag of the per-run files and of the aggregated file.
RUN_FORMAT = "hsv-montecarlo-run/1"
CAMPAIGN_FORMAT = "hsv-montecarlo/1"
_ZIP_MAGIC = b"PK\x03\x04"


def _encode(a: np.ndarray) -> dict:
    a = np.ascontiguousarray(a, dtype="<f4")
    return {"dtype": "<f4", "shape": list(a.shape), "base64": base64.b64encode(a.tobytes()).decode("ascii")}


def _decode(d: dict) -> np.ndarray:
    if d.get("dtype") != "<f4":
        raise CampaignError(f"unsupported dtype {d.get('dtype')!r}")
    a = np.frombuffer(base64.b64decode(d["base64"], validate=True), dtype="<f4")
    return a.reshape(d["shape"]).copy()


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a new temporary file in the same folder and a rename.

    The temporary file is created with ``O_EXCL | O_NOFOLLOW`` and a link at ``path`` is refused
    (:func:`hsv_casadi.core.output_folder.new_file`): nothing is ever written through a link.

    Parameters
    ----------
    path : Path
        Destination.
    data : bytes
        Content.
    """
    with new_file(path, flag="campaign file") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def check_writable(out_dir, subfolder: str = "runs") -> Path:
    """Create ``out_dir`` (and ``subfolder``) if needed and prove a file can be written there; return it as a Path.

    Called before any simulation so that a read-only or impossible ``--out`` fails at once.

    Parameters
    ----------
    out_dir : path
        Campaign folder.
    subfolder : str
        Folder inside ``out_dir`` that must be writable too (``"runs"``; ``""`` for none).
    """
    try:
        check_output_target(out_dir)
    except OutputTargetError as err:
        reason = str(err).split(": ", 1)[-1]
        raise CampaignError(f"output folder {str(out_dir) or repr('')} is not writable: {reason}") from None
    out = Path(out_dir)
    for p in (out, out / subfolder) if subfolder else (out,):
        try:
            links = sorted(e.name for e in os.scandir(p) if e.is_symlink()) if p.is_dir() and not p.is_symlink() else []
        except OSError as err:  # a name too long, a folder the user cannot list
            raise CampaignError(f"output folder {out} cannot be used: {err.strerror or err}") from None
        if p.is_symlink() or links:
            where = p if p.is_symlink() else p / links[0]
            raise CampaignError(f"--out {out}: {where} is a symbolic link; a campaign folder never writes through a "
                                "link: remove it or choose another folder")
    probe = out / subfolder / f".write-test.{os.getpid()}.{os.urandom(4).hex()}"
    try:
        probe.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600))
        probe.unlink()
    except OSError as err:
        raise CampaignError(f"output folder {out} is not writable: {err.strerror or err}") from None
    return out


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
    """Write the :func:`~sims.campaign.run.run_one` ``result`` to ``runs/<id>.json`` atomically; return the path.

    Parameters
    ----------
    out_dir : path
        Campaign folder.
    spec : CampaignSpec
        The campaign (its :meth:`~CampaignSpec.simulation_key` is stored to validate resumes).
    result : dict
        Output of :func:`~sims.campaign.run.run_one`.
    """
    record = {k: v for k, v in result.items() if k not in ("envelopes", "timing", "multipliers")}
    doc = {"format": RUN_FORMAT, "campaign": spec.simulation_key(), "record": record,
           "envelopes": {k: _encode(result["envelopes"][k]) for k in ENVELOPE_NAMES}, "timing": result.get("timing", {})}
    if result.get("multipliers") is not None:  # for the campaign table; not part of the record (campaign.npz)
        doc["multipliers"] = result["multipliers"]
    path = run_path(out_dir, record["id"])
    make_folder(path.parent, flag="campaign folder")
    atomic_write(path, json.dumps(doc, sort_keys=True).encode())
    return path


def load_run(out_dir, spec: CampaignSpec, run_id: str) -> Optional[dict]:
    """The saved run ``run_id`` as ``{"record", "envelopes", "timing", "multipliers"}``, or None if absent or unreadable.

    The record goes through :func:`~sims.campaign.aggregate.validate_record`: one whose metrics
    are NaN, missing or not numbers comes back marked ``"invalid"`` (a failed run), not dropped.
    A file that cannot be attributed to the run (torn write, wrong id) is None, so it is redone.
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
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # absent or torn: redo the run
    if key != spec.simulation_key():
        diff = ", ".join(f"{k}: {key.get(k) if isinstance(key, dict) else None!r} != {v!r}"
                         for k, v in spec.simulation_key().items() if not isinstance(key, dict) or key.get(k) != v)
        raise CampaignError(f"{path} belongs to a different campaign ({diff}); use another --out or delete "
                            "that folder")
    try:
        record = validate_record(doc["record"])
        envelopes = {k: _decode(doc["envelopes"][k]) for k in ENVELOPE_NAMES}
    except (ValueError, KeyError, TypeError, AttributeError):  # CampaignError included: a record naming no run
        return None
    if any(e.shape != (spec.n_envelope,) for e in envelopes.values()):
        return None
    return {"record": record, "envelopes": envelopes, "timing": doc.get("timing", {}),
            "multipliers": doc.get("multipliers")}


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
    atomic_write(path, buf.getvalue())


@dataclass(frozen=True)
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

    @property
    def n_failed(self) -> int:
        """Runs that diverged, hold an invalid record or exceed a threshold."""
        return len(self.aggregates["failing_runs"])

    def scalar(self, name: str) -> np.ndarray:
        """Per-run :data:`~sims.campaign.spec.SCALARS` value (NaN for diverged or invalid runs)."""
        return np.array([s[name] for s in self.run_scalars()], dtype=float)

    def run_scalars(self) -> list:
        """:func:`~sims.campaign.aggregate.run_scalars` of every record, in campaign order (computed once for
        this list of records: a report asks for them many times)."""
        cached = self.__dict__.get("_scalars")
        if cached is None or cached[0] is not self.records or cached[1] != len(self.records):
            cached = (self.records, len(self.records), [run_scalars(r) for r in self.records])
            self.__dict__["_scalars"] = cached
        return cached[2]


def build_campaign_file(out_dir, spec: CampaignSpec, thresholds: Optional[dict] = None) -> Path:
    """Write ``campaign.npz`` from the per-run files, in campaign order; return its path.

    The file has a ``meta_json`` member (UTF-8 JSON bytes as uint8: format, spec, thresholds,
    records, aggregates), the envelope time grid ``t_s``, the envelopes
    ``abs_V_error_mps`` / ``abs_gamma_error_deg`` (float32, runs x windows) and, for
    convenience, the per-run ``max_abs_gamma_error_deg`` / ``max_abs_V_error_mps`` (NaN if
    diverged or invalid) and ``is_corner``.  Nothing in it depends on how or when the runs were computed.

    Parameters
    ----------
    out_dir : path
        Campaign folder (with every run of ``spec`` saved).
    spec : CampaignSpec
        The campaign.
    thresholds : dict, optional
        Failure thresholds for :func:`~sims.campaign.aggregate.aggregate`.
    """
    records, env = [], {k: [] for k in ENVELOPE_NAMES}
    for rid in spec.run_ids():
        saved = load_run(out_dir, spec, rid)
        if saved is None:
            raise CampaignError(f"run {rid} has no valid file {run_path(out_dir, rid)}; run the campaign first")
        records.append(saved["record"])
        for k in ENVELOPE_NAMES:
            env[k].append(saved["envelopes"][k])
    th = check_thresholds(thresholds)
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


def _read_member(zf: zipfile.ZipFile, name: str, p: Path) -> np.ndarray:
    try:
        with zf.open(f"{name}.npy") as f:
            return np.lib.format.read_array(io.BytesIO(f.read()), allow_pickle=False)
    except KeyError:
        raise CampaignError(f"{p} is not a campaign file: the archive has no {name} member "
                            "(expected a campaign.npz written by hsv montecarlo)") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as err:
        raise CampaignError(f"{p} is not a campaign file: member {name} is damaged ({err})") from None
    except ValueError:  # e.g. an object array: never unpickled, and numpy's advice to do so is not passed on
        raise CampaignError(f"{p} is not a campaign file: member {name} is not a plain array") from None


def _parse_meta(meta_bytes: np.ndarray, p: Path) -> dict:
    try:
        meta = json.loads(bytes(meta_bytes.astype(np.uint8, copy=False)).decode())
    except (ValueError, TypeError) as err:
        raise CampaignError(f"{p} is not a campaign file: its metadata is not JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != CAMPAIGN_FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        raise CampaignError(f"{p} is not a campaign file (format {fmt!r}, expected {CAMPAIGN_FORMAT!r})")
    return meta


#: Largest metadata member read: ~2 kB a run for the largest campaign (sims.campaign.MAX_RUNS) and then some.
_META_MAX = 512 * 1024 * 1024
#: Largest header of a member ``.npy`` (NumPy writes 128 bytes for these arrays).
_NPY_HEADER_MAX = 4096


def _member_fits(zf: zipfile.ZipFile, name: str, n_records: int, p: Path) -> bool:
    """Refuse a member larger than its share of the records allows (before it is decompressed)."""
    try:
        size = zf.getinfo(f"{name}.npy").file_size
    except KeyError:
        return True  # _read_member names the missing member
    windows = 1 + int(DURATION_RANGE[1] / ENVELOPE_WINDOW_S)
    limit = _NPY_HEADER_MAX + 8 * windows * (1 if name == "t_s" else max(n_records, 1))
    if size > limit:
        raise CampaignError(f"{p} is not a valid campaign file: member {name} declares {size} bytes, more than "
                            f"{n_records} runs can hold")
    return True


def load_campaign(path) -> Campaign:
    """Reload a ``campaign.npz`` written by :func:`build_campaign_file`, checking that it is one.

    Refuses (:class:`CampaignError`, one line naming the file and the reason) a missing or
    empty file, a file that is not a zip archive, a truncated or damaged archive, an archive
    of something else, and metadata of another format.  The run records are validated
    (:func:`~sims.campaign.aggregate.validate_record`) and the aggregates recomputed from them,
    so an edited or damaged record shows as a failed run instead of disappearing.

    Parameters
    ----------
    path : path
        The file (or its campaign folder).
    """
    p = Path(check_path_text(path, "campaign file"))
    try:
        if p.is_dir():
            p = p / "campaign.npz"
        with open(p, "rb") as f:
            head = f.read(4)
    except OSError as err:
        raise CampaignError(f"cannot load campaign file {p}: {err.strerror or err}") from None
    if not head:
        raise CampaignError(f"{p} is not a campaign file: the file is empty")
    if head != _ZIP_MAGIC:
        raise CampaignError(f"{p} is not a campaign file: not a zip archive (expected a campaign.npz written by "
                            "hsv montecarlo)")
    try:
        with zipfile.ZipFile(p) as zf:
            info = zf.getinfo("meta_json.npy") if "meta_json.npy" in zf.namelist() else None
            if info is not None and info.file_size > _META_MAX:
                raise CampaignError(f"{p} is not a valid campaign file: its metadata declares {info.file_size} bytes "
                                    f"(at most {_META_MAX})")
            meta_bytes = _read_member(zf, "meta_json", p)
            meta = _parse_meta(meta_bytes, p)
            # Sizes the metadata declares are checked against the archive before anything is allocated.
            n_records = len(meta["records"]) if isinstance(meta.get("records"), list) else 0
            arrays = {k: _read_member(zf, k, p) for k in ("t_s",) + ENVELOPE_NAMES
                      if _member_fits(zf, k, n_records, p)}
    except (zipfile.BadZipFile, zlib.error, EOFError) as err:
        raise CampaignError(f"{p} is not a campaign file: truncated or damaged zip archive ({err})") from None
    try:
        spec = CampaignSpec.from_dict(meta["spec"])
        thresholds = check_thresholds(meta["thresholds"])
        records = [validate_record(r) for r in meta["records"]]
    except (KeyError, TypeError, ValueError) as err:
        raise CampaignError(f"{p} is not a valid campaign file: {err}") from None
    n, windows = len(records), spec.n_envelope
    if spec.n_runs != n:  # before listing the spec's run ids: a declared count is not trusted
        raise CampaignError(f"{p} is not a valid campaign file: its spec declares {spec.n_runs} runs, it holds {n}")
    if [r["id"] for r in records] != spec.run_ids() or any(arrays[k].shape != (n, windows) for k in ENVELOPE_NAMES):
        raise CampaignError(f"{p} is not a valid campaign file: its records or envelopes do not match its spec")
    return Campaign(spec, thresholds, records, aggregate(records, thresholds), arrays["t_s"],
                    arrays["abs_V_error_mps"], arrays["abs_gamma_error_deg"], p)
