"""Simulation studies of the paper's Section 4: scenarios, the sampled-data closed loop, the Table 1
uncertainty, the closed-form-vs-QP allocation study, campaigns and figures."""
from .closed_loop import SimulationDiverged, run_closed_loop
from .campaign import CampaignSpec, aggregate, load_campaign, percentiles, plot_campaign, run_campaign, run_one
from .plots import plot_scenario, scenario_figures
from .scenarios import SCENARIOS, KappaSchedule, Scenario, SimulationOptions, save_results, simulate_scenario

__all__ = ["CampaignSpec", "KappaSchedule", "SCENARIOS", "Scenario", "SimulationDiverged", "SimulationOptions",
           "aggregate", "load_campaign", "percentiles", "plot_campaign", "run_campaign", "run_closed_loop", "run_one",
           "save_results", "scenario_figures", "simulate_scenario"]
