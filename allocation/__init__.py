"""Elevator / thrust-vectoring nozzle allocation.

* :mod:`allocation.closed_form`: the paper's kappa split, eq. (35), clipped;
* :mod:`allocation.qp`: a position- and rate-limited QP (OSQP, and an exact active-set solution
  that the compiled closed loop embeds).

Both use the one effectiveness model :mod:`hsv_casadi.core.effectiveness` (q_bar, T, E, T l).
"""
from .closed_form import AllocationResult, allocate, closed_form_allocation_function
from .qp import QPAllocationResult, QPAllocator, QPAllocatorSettings, exact_allocation, exact_allocation_function

__all__ = ["AllocationResult", "QPAllocationResult", "QPAllocator", "QPAllocatorSettings", "allocate",
           "closed_form_allocation_function", "exact_allocation", "exact_allocation_function"]
