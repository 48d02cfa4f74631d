"""Trim at arbitrary flight conditions, warm-started sweeps and V-h trim maps."""
from .solver import RESIDUAL_TOLERANCE, TrimPoint, memoized_trim, trim
from .trim_map import STATUS_NAMES, TrimMap, plot_trim_map, trim_map, trim_sweep

__all__ = ["RESIDUAL_TOLERANCE", "STATUS_NAMES", "TrimMap", "TrimPoint", "memoized_trim", "plot_trim_map", "trim",
           "trim_map", "trim_sweep"]
