"""Elevator / thrust-vectoring nozzle allocation.

* :mod:`allocation.closed_form`: the paper's kappa split, eq. (35), clipped;
* :mod:`allocation.qp`: a position- and rate-limited QP and its exact active-set solution (which the
  compiled closed loop embeds);
* :mod:`allocation.osqp_allocator`: the same QP solved by OSQP from Python (``QPAllocator``), imported
  on its own so that a simulation does not load OSQP and SciPy's sparse matrices.

Both use the one effectiveness model :mod:`hsv_casadi.core.effectiveness` (q_bar, T, E, T l).
"""
from .closed_form import AllocationResult, allocate, closed_form_allocation_function
from .qp import QPAllocatorSettings, exact_allocation, exact_allocation_function

__all__ = ["AllocationResult", "QPAllocatorSettings", "allocate", "closed_form_allocation_function", "exact_allocation",
           "exact_allocation_function"]
