"""Simulation studies of the paper's Section 4: scenarios, the sampled-data closed loop, the Table 1
uncertainty, the closed-form-vs-QP allocation study, campaigns and figures."""
from hsv_casadi.core.lazy import lazy_exports

from .closed_loop import SimulationDiverged, run_closed_loop
from .scenarios import SCENARIOS, KappaSchedule, Scenario, SimulationOptions, save_results, simulate_scenario

# Imported on first use: ``hsv simulate`` needs neither the campaign package nor (with --no-plots) the figures.
_LAZY = {**dict.fromkeys(("plot_scenario", "scenario_figures"), "plots"),
         **dict.fromkeys(("CampaignSpec", "aggregate", "load_campaign", "percentiles", "plot_campaign", "run_campaign",
                          "run_one"), "campaign")}
__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

__all__ = ["CampaignSpec", "KappaSchedule", "SCENARIOS", "Scenario", "SimulationDiverged", "SimulationOptions",
           "aggregate", "load_campaign", "percentiles", "plot_campaign", "plot_scenario", "run_campaign",
           "run_closed_loop", "run_one", "save_results", "scenario_figures", "simulate_scenario"]
