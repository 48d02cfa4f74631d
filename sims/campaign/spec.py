"""What a campaign simulates (:class:`CampaignSpec`), its run ids, and the checks on its limits."""
from __future__ import annotations

import dataclasses
import math
import re
import shlex
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional

import numpy as np

from hsv_casadi.core.errors import HsvError
from hsv_casadi.core.params import VehicleParams, field_names
from hsv_casadi.core.uncertain import PAPER_PARAMETERS, n_corners
from hsv_casadi.core.validation import DURATION_RANGE
from sims.scenarios import SCENARIOS, SimulationOptions
from sims.study import Study

#: Number of constant corners of the Table 1 box of the paper's parameter set (2^5 = 32); a campaign's own
#: count is :attr:`CampaignSpec.n_corners`.
N_CORNERS = n_corners(PAPER_PARAMETERS)
#: Width of the envelope windows, s (the envelopes are the maxima over [k, k + 1) s of the 20 Hz history).
ENVELOPE_WINDOW_S = 1.0
#: The paper's reading of the flight-path tracking (Section 4): within 3.5 % of the reference step, %.
PAPER_GAMMA_PCT = 3.5
#: Names of the envelope arrays (units in the name).
ENVELOPE_NAMES = ("abs_V_error_mps", "abs_gamma_error_deg")
#: Per-run scalars summarized by percentiles (worst value over the scenario's kappa runs): name -> (unit,
#: description).  The one definition of them: the statistics, the thresholds, the campaign table (``runs.csv``)
#: and its schema (``runs.schema.json``, :mod:`sims.campaign.table`) all read it.
SCALAR_FIELDS: dict = {
    "max_abs_gamma_error_deg": ("deg", "peak |gamma - gamma_r| over every controller step, worst kappa run"),
    "max_abs_V_error_mps": ("m/s", "peak |V - V_r| over every controller step, worst kappa run"),
    "gamma_error_pct_of_step": ("%", "peak |gamma - gamma_r| over the largest gamma command step, in % (the paper's "
                                     "3.5 % reading), worst kappa run"),
    "rms_gamma_error_deg": ("deg", "RMS of gamma - gamma_r over the run, worst kappa run"),
    "rms_V_error_mps": ("m/s", "RMS of V - V_r over the run, worst kappa run"),
    "max_abs_delta_e_deg": ("deg", "peak |delta_e| (elevator deflection), worst kappa run"),
    "max_abs_phi_deg": ("deg", "peak |phi| (nozzle deflection), worst kappa run"),
    "max_beta_c": ("1", "peak throttle command beta_c, worst kappa run"),
}
SCALARS = tuple(SCALAR_FIELDS)
EFFECTORS = ("throttle", "elevator", "nozzle")
PERCENTILES = (5, 50, 95)
#: Ceiling on the number of runs of one campaign (the run list, its files and the campaign file grow with it;
#: 1e5 runs of 800 s are ~2 months of one core).  ``allow_large`` lifts it.
MAX_RUNS = 100_000

_RUN_ID = re.compile(r"^(seed|corner)-(\d+)$")


class CampaignError(HsvError, ValueError):
    """A campaign cannot run or load as asked (bad spec, foreign run files, missing dask, bad file)."""


class WorkerLostError(CampaignError):
    """A worker process ended while it held runs (killed, out of memory): an environment failure.

    The runs finished before it are saved; running the same campaign again resumes from them.
    """


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign simulates.

    A campaign flies one study (:class:`sims.study.Study`) for many realizations: either ``study``
    (every value of the runs; the override fields below must then be left unset) or the shipped
    study named ``scenario`` with the overrides below (the flags of ``hsv montecarlo``).

    Attributes
    ----------
    scenario : str
        A shipped study (:data:`sims.scenarios.SCENARIOS`, default ``"paper-case2"``); with ``study``,
        that study's scenario name.
    runs : int
        Number N of random realizations, >= 0; realization i uses seed ``seed + i``.
    seed : int
        Base seed S, >= 0.
    corners : bool
        Also run the :attr:`n_corners` constant corners of the box of the uncertain parameters
        (``uncertainty_corner = 0 .. n_corners - 1``; 32 for the paper's Table 1).
    allocator, controller_kind, backend : str
        Passed unchanged to :class:`sims.scenarios.SimulationOptions`.
    duration : float, optional
        Simulated time override, s (None: the scenario's).
    vehicle : tuple of (name, value)
        :class:`~hsv_casadi.core.params.VehicleParams` overrides, as ``hsv simulate --set NAME=VALUE``
        (a dict is accepted and sorted by name).
    start : str
        ``"nominal-trim"`` (default) or ``"uncertain-trim"`` (:class:`sims.scenarios.SimulationOptions`).
    uncertainty_timescale : float, optional
        Integral time scale of the Table 1 process, s (``math.inf``: constant; None: the default 10 s).
    study : Study, optional
        The study every run flies (seed or corner set per run).
    """

    scenario: str = "paper-case2"
    runs: int = 100
    seed: int = 1
    corners: bool = False
    allocator: Optional[str] = None
    controller_kind: Optional[str] = None
    duration: Optional[float] = None
    backend: Optional[str] = None
    vehicle: tuple = ()
    start: Optional[str] = None
    uncertainty_timescale: Optional[float] = None
    study: Optional[Study] = None

    def __post_init__(self) -> None:
        if self.study is not None:
            if not isinstance(self.study, Study):
                raise CampaignError(f"study must be a sims.study.Study, got {type(self.study).__name__}")
            given = [k for k in _OVERRIDES if getattr(self, k) is not None] + (["vehicle"] if self.vehicle else [])
            if given:
                raise CampaignError(f"{', '.join(given)}: set these in the study (Study.replace) when a study is given")
            object.__setattr__(self, "scenario", self.study.scenario.name)
        else:
            if self.scenario not in SCENARIOS:
                raise CampaignError(f"unknown scenario {self.scenario!r}; valid names: {', '.join(SCENARIOS)}")
            base = _shipped_options(self.scenario)
            shipped = {"allocator": base.controller.allocator, "controller_kind": base.controller_kind,
                       "backend": base.backend, "start": base.start}
            for k, v in shipped.items():  # the shipped study's own values, named in the record
                if getattr(self, k) is None:
                    object.__setattr__(self, k, v)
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
            lo, hi = DURATION_RANGE
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not lo < d <= hi:
                raise CampaignError(f"duration must be in ({lo:g}, {hi:g}] s, got {d!r}")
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

    @property
    def n_runs(self) -> int:
        """Number of runs: the random realizations plus the corners if asked."""
        return self.runs + (self.n_corners if self.corners else 0)

    @property
    def n_corners(self) -> int:
        """Number of constant corners of the box of the runs' uncertain parameters: 2^n (32 for the paper's five)."""
        return 2 ** len(self.options("seed", self.seed).uncertainty.parameters)

    def run_ids(self) -> list:
        """Ids of every run in campaign order: ``seed-SSSSS`` for S..S+N-1, then ``corner-00`` .. ``corner-<n_corners - 1>``."""
        ids = [seed_id(self.seed + i) for i in range(self.runs)]
        if self.corners:
            ids += [corner_id(k) for k in range(self.n_corners)]
        return ids

    def scenario_object(self):
        """The :class:`sims.scenarios.Scenario`, with the duration override applied."""
        if self.study is not None:
            return self.study.scenario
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

    def options(self, kind: str, number: int) -> SimulationOptions:
        """The :class:`~sims.scenarios.SimulationOptions` of one run (``kind`` "seed" or "corner")."""
        if self.study is not None:
            base = self.study.options
            try:
                if kind == "corner":
                    return dataclasses.replace(base, seed=1, nominal=False, uncertainty_corner=int(number))
                return dataclasses.replace(base, seed=int(number), nominal=False, uncertainty_corner=None)
            except ValueError as err:
                raise CampaignError(str(err.args[0] if err.args else err)) from None
        try:
            base = _shipped_options(self.scenario)
            common = dict(controller=dataclasses.replace(base.controller, allocator=self.allocator),
                          controller_kind=self.controller_kind, backend=self.backend,
                          params=base.params.replace(**dict(self.vehicle)), start=self.start,
                          # another kind than the study's flies its own defaults (as a study file's [controller] kind)
                          kind_settings=base.kind_settings if self.controller_kind == base.controller_kind else None)
            if self.uncertainty_timescale is not None:
                common["uncertainty"] = dataclasses.replace(base.uncertainty,
                                                            correlation_time=float(self.uncertainty_timescale))
            if kind == "corner":
                # seed 1 is hsv simulate's default; a corner replaces the random realization altogether.
                return dataclasses.replace(base, seed=1, nominal=False, uncertainty_corner=int(number), **common)
            return dataclasses.replace(base, seed=int(number), nominal=False, uncertainty_corner=None, **common)
        except (ValueError, KeyError) as err:
            raise CampaignError(str(err.args[0] if err.args else err)) from None

    def reproduce_command(self, run_id: str) -> str:
        """The ``hsv simulate`` command that reproduces run ``run_id`` exactly.

        With a study, the command names the campaign folder's ``study.toml`` (run it from that folder).
        """
        kind, number = parse_run_id(run_id, self.n_corners)
        if self.study is not None:
            words = ["hsv", "simulate", "--study", STUDY_FILE]
            words += ["--corner", str(number)] if kind == "corner" else ["--seed", str(number)]
            return " ".join(shlex.quote(w) for w in words)
        words = ["hsv", "simulate", "--scenario", self.scenario]
        words += ["--corner", str(number)] if kind == "corner" else ["--seed", str(number)]
        words += ["--allocator", self.allocator, "--controller", self.controller_kind]
        if self.duration is not None:
            words += ["--duration", repr(self.duration)]
        if self.backend != "compiled":
            words += ["--backend", self.backend]
        if self.start != "nominal-trim":
            words += ["--start", self.start]
        if self.uncertainty_timescale is not None:
            ts = self.uncertainty_timescale
            words += ["--uncertainty-timescale", "constant" if ts == math.inf else repr(ts)]
        for name, value in self.vehicle:
            words += ["--set", f"{name}={value!r}"]
        return " ".join(shlex.quote(w) for w in words)

    def to_dict(self) -> dict:
        """JSON-ready fields (``vehicle`` as [name, value] lists)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "study"}
        d["vehicle"] = [list(p) for p in self.vehicle]
        if self.study is not None:  # the whole study, as its file (no key at all for the shipped-study form)
            d["study"] = self.study.to_toml()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "CampaignSpec":
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["vehicle"] = tuple(tuple(p) for p in d.get("vehicle", ()))
        if d.get("study") is not None:
            d["study"] = Study.from_text(d["study"], "campaign file: study")
            for k in _OVERRIDES:  # recorded as None with a study
                d[k] = None
        return cls(**d)

    def simulation_key(self) -> dict:
        """The fields that determine each run's result (not the run list): per-run files must match them."""
        d = self.to_dict()
        for k in ("runs", "seed", "corners"):
            d.pop(k)
        return d


#: Override fields of the shipped-study form (not given: the shipped study's own value).
_OVERRIDES = ("allocator", "controller_kind", "duration", "backend", "start", "uncertainty_timescale")
#: The study file a campaign folder holds (written by ``hsv montecarlo``; its runs' reproduce commands name it).
STUDY_FILE = "study.toml"


@lru_cache(maxsize=None)
def _shipped_options(name: str) -> SimulationOptions:
    """The run options of the shipped study ``name`` (read once per process)."""
    return Study.from_scenario(name).options


def seed_id(seed: int) -> str:
    """Run id of the random realization with ``seed``, e.g. ``seed-00042``.

    Parameters
    ----------
    seed : int
        Seed of the realization, >= 0.
    """
    return f"seed-{int(seed):05d}"


def corner_id(k: int) -> str:
    """Run id of corner ``k`` (0 .. n_corners - 1; at least two digits), e.g. ``corner-07``.

    Parameters
    ----------
    k : int
        Corner index in the order of :func:`sims.uncertainty.corners`.
    """
    return f"corner-{int(k):02d}"


def parse_run_id(run_id: str, n_corners: Optional[int] = N_CORNERS) -> tuple:
    """``("seed", S)`` or ``("corner", k)`` from a run id.

    Parameters
    ----------
    run_id : str
        ``seed-SSSSS`` or ``corner-KK``.
    n_corners : int or None
        Corners of the campaign (:attr:`CampaignSpec.n_corners`; default the paper's 32): ``k`` must be
        below it.  None checks the id's form only.
    """
    m = _RUN_ID.match(str(run_id))
    if not m or (m.group(1) == "corner" and n_corners is not None and not 0 <= int(m.group(2)) < n_corners):
        which = "corner-<N>" if n_corners is None else f"corner-<0..{n_corners - 1}>"
        raise CampaignError(f"bad run id {run_id!r}: expected seed-<N> or {which}")
    return m.group(1), int(m.group(2))


def check_run_count(spec: CampaignSpec, allow_large: bool = False) -> int:
    """Refuse a campaign of more than :data:`MAX_RUNS` runs unless ``allow_large``; return its run count.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    allow_large : bool
        Lift the ceiling (the user means it).
    """
    if spec.n_runs > MAX_RUNS and not allow_large:
        raise CampaignError(f"runs = {spec.n_runs} is above the ceiling of {MAX_RUNS} runs per campaign; "
                            f"valid range [1, {MAX_RUNS}] (pass --allow-large / allow_large=True if you mean it)")
    return spec.n_runs


def check_thresholds(thresholds) -> dict:
    """Failure thresholds as a sorted ``{scalar name: limit}``: names in :data:`SCALARS`, limits finite and >= 0.

    ``None`` values are dropped (no threshold).  A NaN limit would disable the comparison
    silently, hence refused.

    Parameters
    ----------
    thresholds : dict or None
        ``{scalar name: limit}``.
    """
    th = {}
    for k, v in (thresholds or {}).items():
        if v is None:
            continue
        try:
            limit = float(v)
        except (TypeError, ValueError):
            raise CampaignError(f"threshold {k} = {v!r} is not a number; valid range [0, inf)") from None
        if not (math.isfinite(limit) and limit >= 0):
            raise CampaignError(f"threshold {k} = {v!r} is not valid; valid range: a finite number >= 0")
        th[str(k)] = limit
    bad = sorted(set(th) - set(SCALARS))
    if bad:
        raise CampaignError(f"unknown threshold(s) {', '.join(bad)}; valid names: {', '.join(SCALARS)}")
    return dict(sorted(th.items()))
