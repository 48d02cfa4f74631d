"""The registry of uncertain parameters: one entry per multiplier the model can apply.

Each :class:`UncertainParameter` names the model term it multiplies (``term``, a name the model
knows, :data:`MODEL_TERMS`), its 3-sigma bounds (symmetric about 1, as
:class:`sims.uncertainty.UncertaintySettings` requires) and where the numbers come from.  A
*parameter set* is a tuple of registry names: the model's ``p`` input holds one multiplier per name,
in that order, and every size that depends on the set (the ``p`` vector, the corners of the box, the
columns of a realization, the exported C) follows from it.  :data:`PAPER_PARAMETERS` is the
paper's set (Table 1, order of eq. (42)), the default everywhere.

Import-cheap (standard library only): the command line reads it to word its help.
"""
from __future__ import annotations


from dataclasses import dataclass

from .errors import InputRangeError
from .validation import nearest_name


@dataclass(frozen=True)
class UncertainParameter:
    """One multiplicative uncertainty: ``term`` (a name in :data:`MODEL_TERMS`) is multiplied by it."""

    name: str
    term: str
    bounds: tuple[float, float]  # 3-sigma limits, lo < 1 < hi, symmetric about 1
    description: str
    source: str


#: The model terms a multiplier can scale (``core/model.py`` applies each where its comment says).
MODEL_TERMS: dict[str, str] = {
    "C_L": "lift coefficient C_L = C_L^alpha alpha (eq. (5))",
    "C_D": "drag coefficient C_D(alpha) (eq. (5))",
    "C_M_alpha": "pitching-moment coefficient C_M(alpha) (eq. (5))",
    "C_M_q": "pitch-damping coefficient C_M(q) (eq. (5)) and M_q of eq. (8)",
    "c_e": "elevator coefficient c_e of C_M(delta_e) = c_e (delta_e - alpha) (eqs. (2), (5))",
    "C_T": "thrust coefficient C_T(beta) (eq. (5)); also the thrust per throttle of eq. (28)",
    "mass": "vehicle mass m in eqs. (1), (10), (28) (the pitch inertia is not scaled)",
}

_P = "paper Table 1 (3-sigma bounds), eq. (42)"
_REGISTRY = (
    UncertainParameter("eps_CL_alpha", "C_L", (0.745, 1.255), "lift-curve slope multiplier", _P),
    UncertainParameter("eps_CD_alpha", "C_D", (0.88, 1.12), "drag coefficient multiplier", _P),
    UncertainParameter("eps_CM_alpha", "C_M_alpha", (0.85, 1.15), "pitching-moment coefficient multiplier", _P),
    UncertainParameter("eps_CM_q", "C_M_q", (0.475, 1.525), "pitch-damping coefficient multiplier", _P),
    UncertainParameter("eps_CM_delta_e", "c_e", (0.925, 1.075), "elevator effectiveness multiplier", _P),
    # Beyond the paper: the bounds are assumptions (docs/FIDELITY.md, "Uncertain-parameter registry").
    UncertainParameter("eps_CT", "C_T", (0.9, 1.1), "thrust coefficient multiplier",
                       "assumption (not in the paper): +-10 % on the engine fit of eq. (5), 3 sigma"),
    UncertainParameter("eps_mass", "mass", (0.95, 1.05), "vehicle mass multiplier",
                       "assumption (not in the paper): +-5 % on m (fuel state, payload), 3 sigma"),
)

#: Every known uncertain parameter by name, in registry order (the paper's five first).
UNCERTAIN_PARAMETERS: dict[str, UncertainParameter] = {q.name: q for q in _REGISTRY}

#: The paper's five multipliers of Table 1, in the order of eq. (42): the default parameter set.
PAPER_PARAMETERS: tuple[str, ...] = ("eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e")


def check_parameter_set(names) -> tuple[str, ...]:
    """``names`` as a tuple of registry names: non-empty, no duplicates, each known (each term once).

    Raises
    ------
    InputRangeError
        One line; an unknown name is answered with the nearest valid one and the list of valid names.
    """
    if isinstance(names, str):
        names = (names,)
    try:
        names = tuple(names)
    except TypeError:
        raise InputRangeError(f"uncertain parameters must be a sequence of names, got {names!r}") from None
    if not names:
        raise InputRangeError(f"the uncertain parameter set is empty; valid names: {', '.join(UNCERTAIN_PARAMETERS)}")
    seen: dict = {}
    for name in names:
        if name not in UNCERTAIN_PARAMETERS:
            near = nearest_parameter(str(name))
            hint = f"did you mean {near}? " if near else ""
            raise InputRangeError(f"unknown uncertain parameter {name!r}; {hint}valid: {', '.join(UNCERTAIN_PARAMETERS)}")
        if name in seen:
            raise InputRangeError(f"uncertain parameter {name} is given twice in {', '.join(names)}")
        term = UNCERTAIN_PARAMETERS[name].term
        if term in seen.values():
            other = next(k for k, v in seen.items() if v == term)
            raise InputRangeError(f"uncertain parameters {other} and {name} both multiply {term}")
        seen[name] = term
    return names


def nearest_parameter(text: str) -> str:
    """The registry name nearest to ``text``: the same name in another case, else the first one ``text`` begins,
    else difflib's closest."""
    return nearest_name(text, UNCERTAIN_PARAMETERS, cutoff=0.0) or ""


def parameter_bounds(names) -> tuple[tuple[float, float], ...]:
    """The registry's 3-sigma bounds of the parameter set ``names``, in its order."""
    return tuple(UNCERTAIN_PARAMETERS[n].bounds for n in check_parameter_set(names))


def n_corners(names) -> int:
    """Number of corners of the box of the parameter set ``names``: 2^len(names) (32 for the paper's)."""
    return 2 ** len(check_parameter_set(names))
