"""Simulation studies of the paper's Section 4: scenarios, the sampled-data closed loop, the Table 1
uncertainty, the closed-form-vs-QP allocation study, campaigns and figures."""
from .closed_loop import SimulationDiverged, run_closed_loop
from .plots import plot_scenario, scenario_figures
from .scenarios import SCENARIOS, KappaSchedule, Scenario, SimulationOptions, save_results, simulate_scenario

#: Names of :mod:`sims.campaign`, imported on first use (PEP 562): ``hsv simulate`` does not need it.
_CAMPAIGN_NAMES = ("CampaignSpec", "aggregate", "load_campaign", "percentiles", "plot_campaign", "run_campaign",
                   "run_one")


def __getattr__(name: str):
    if name in _CAMPAIGN_NAMES:
        from . import campaign  # noqa: PLC0415 - start-up time of hsv simulate

        return getattr(campaign, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_CAMPAIGN_NAMES))


__all__ = ["CampaignSpec", "KappaSchedule", "SCENARIOS", "Scenario", "SimulationDiverged", "SimulationOptions",
           "aggregate", "load_campaign", "percentiles", "plot_campaign", "run_campaign", "run_closed_loop", "run_one",
           "save_results", "scenario_figures", "simulate_scenario"]
