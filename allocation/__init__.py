"""Elevator / thrust-vectoring nozzle allocation: the closed-form kappa split of eq. (35) and its filter (36)-(37)."""
from .closed_form import (AllocationResult, KappaFilterSettings, allocate, closed_form_allocation_function,
                          filter_kappa, kappa_filter_step_function)

__all__ = ["AllocationResult", "KappaFilterSettings", "allocate", "closed_form_allocation_function", "filter_kappa",
           "kappa_filter_step_function"]
