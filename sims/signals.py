"""Every signal a run logs (its history, ``histories.npz``): name -> (unit, long name), one place.

The names are the history's own keys, except the uncertain multipliers: the history (and so
``histories.npz``, whose bytes stay as they were) stores the j-th multiplier as ``p<j>``
(:func:`sims.exogenous.history_names`), and the labelled datasets (:mod:`sims.results`: the
``xarray.Dataset``, ``histories.nc``) name it by the registry (``eps_CL_alpha``, ...,
:mod:`hsv_casadi.core.uncertain`), as ``uncertainty.csv`` and the campaign table do; the dataset
variable keeps the ``histories.npz`` key in its ``histories_npz_key`` attribute.

Units: SI, ``"1"`` for a dimensionless number (a flag 0/1 included); the L1 estimates' ``chi``
multiplies the norm of a loop's state, whose entries have different units (``"mixed"``).
"""
from __future__ import annotations

from hsv_casadi.core.model import INPUT_NAMES, INPUT_UNITS, STATE_NAMES, STATE_UNITS
from hsv_casadi.core.uncertain import UNCERTAIN_PARAMETERS

_STATE_LONG = {"V": "speed", "h": "altitude", "alpha": "angle of attack", "gamma": "flight-path angle",
               "q": "pitch rate", "beta": "throttle setting (engine state)", "beta_dot": "throttle rate"}
_INPUT_LONG = {"beta_c": "throttle command (applied)", "delta_e": "elevator deflection (applied)",
               "phi": "thrust-vectoring nozzle deflection (applied)"}
_LOOPS = {"pitch": ("pitch", "rad/s^2"), "flight_path": ("flight-path", "rad"), "velocity": ("velocity", "1")}


def _unit(u: str) -> str:
    return "1" if u == "-" else u


#: name -> (unit, long name) of every history key (the multipliers under their registry names).
SIGNALS: dict = {"t": ("s", "time")}
SIGNALS.update({n: (_unit(u), _STATE_LONG[n]) for n, u in zip(STATE_NAMES, STATE_UNITS)})
SIGNALS["theta"] = ("rad", "pitch angle alpha + gamma")
SIGNALS.update({n: (_unit(u), _INPUT_LONG[n]) for n, u in zip(INPUT_NAMES, INPUT_UNITS)})
SIGNALS.update({
    "V_r": ("m/s", "speed reference (command filter output)"),
    "V_r_dot": ("m/s^2", "rate of the speed reference"),
    "gamma_r": ("rad", "flight-path angle reference (command filter output)"),
    "gamma_r_dot": ("rad/s", "rate of the flight-path angle reference"),
    "theta_c": ("rad", "pitch angle command of the flight-path loop"),
    "delta_M_c": ("rad/s^2", "pitch acceleration command of the pitch loop (moment over pitch inertia)"),
    "kappa_f": ("1", "filtered allocation share kappa (nozzle share of the pitch moment)"),
    "beta_c_unclipped": ("1", "throttle command before its limits"),
    "delta_e_unclipped": ("rad", "elevator command before its limits"),
    "sin_phi_unclipped": ("1", "sine of the nozzle command before its limits"),
    "sat_throttle": ("1", "throttle at a limit (0 or 1)"),
    "sat_elevator": ("1", "elevator at a limit (0 or 1)"),
    "sat_nozzle": ("1", "nozzle at a limit (0 or 1)"),
})
for _loop, (_what, _sigma_unit) in _LOOPS.items():
    SIGNALS[f"{_loop}.omega"] = ("1", f"L1 estimate omega (input gain) of the {_what} loop")
    SIGNALS[f"{_loop}.chi"] = ("mixed", f"L1 estimate chi (gain on the state norm) of the {_what} loop")
    SIGNALS[f"{_loop}.sigma"] = (_sigma_unit, f"L1 estimate sigma (matched disturbance) of the {_what} loop")
SIGNALS.update({
    "model_dynamic_pressure": ("Pa", "dynamic pressure the controller's model uses"),
    "model_thrust": ("N", "thrust the controller's model uses"),
    "allocated_moment": ("N m", "pitch moment the allocation asks of the effectors"),
    "delta_e_prev": ("rad", "elevator command of the previous step"),
    "phi_prev": ("rad", "nozzle command of the previous step"),
    "dynamic_pressure": ("Pa", "dynamic pressure of the plant"),
    "thrust": ("N", "thrust of the plant"),
    "control_moment": ("N m", "pitch moment of the effectors on the plant"),
    "V_c": ("m/s", "speed command"),
    "gamma_c": ("rad", "flight-path angle command"),
    "kappa_c": ("1", "allocation share command kappa"),
    "V_error": ("m/s", "speed tracking error V - V_r"),
    "gamma_error": ("rad", "flight-path tracking error gamma - gamma_r"),
})
for _q in UNCERTAIN_PARAMETERS.values():
    SIGNALS[_q.name] = ("1", f"{_q.description} ({_q.term}), uncertainty multiplier")


def dataset_name(key: str, parameters: tuple) -> str:
    """The dataset name of history key ``key``: ``p<j>`` becomes the j-th name of ``parameters``, others stay."""
    if key.startswith("p") and key[1:].isdigit() and int(key[1:]) < len(parameters):
        return parameters[int(key[1:])]
    return key


def signal_info(name: str) -> tuple:
    """(unit, long name) of the dataset variable ``name``; a name no entry knows is ``("unknown", name)``."""
    return SIGNALS.get(name, ("unknown", name))
