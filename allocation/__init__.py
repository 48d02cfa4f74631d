"""Elevator / thrust-vectoring nozzle allocation.

* :mod:`allocation.closed_form`: the paper's kappa split, eq. (35), clipped, and its filter (36)-(37);
* :mod:`allocation.qp`: a position- and rate-limited QP and its exact active-set solution (which the
  compiled closed loop embeds); :mod:`allocation.osqp_allocator`: the same QP solved by OSQP;
* :mod:`allocation.compare`: ``hsv compare-allocation``.
"""
from .closed_form import (AllocationResult, KappaFilterSettings, allocate, closed_form_allocation_function,
                          filter_kappa, kappa_filter_step_function)
from .osqp_allocator import QPAllocationResult, QPAllocator
from .qp import QPAllocatorSettings, exact_allocation, exact_allocation_function

__all__ = ["AllocationResult", "KappaFilterSettings", "QPAllocationResult", "QPAllocator", "QPAllocatorSettings",
           "allocate", "closed_form_allocation_function", "exact_allocation", "exact_allocation_function",
           "filter_kappa", "kappa_filter_step_function"]
