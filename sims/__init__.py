"""Simulation studies of the paper's Section 4: references, uncertainty, the sampled-data closed loop.

Exports are resolved lazily: the controller imports :mod:`sims.references` (the reference
filters (38)-(41) run inside the controller step), and an eager import of the closed loop here
would make that circular.
"""
import importlib

_EXPORTS = {
    "SCENARIOS": "scenarios", "KappaSchedule": "scenarios", "Scenario": "scenarios", "SimulationOptions": "scenarios",
    "save_results": "scenarios", "simulate_scenario": "scenarios", "SimulationDiverged": "closed_loop",
    "run_closed_loop": "closed_loop", "plot_scenario": "plots", "scenario_figures": "plots",
    "CampaignSpec": "campaign", "run_campaign": "campaign", "run_one": "campaign",
    "load_campaign": "campaign", "plot_campaign": "campaign", "aggregate": "campaign",
    "percentiles": "campaign",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
