"""Elevator / thrust-vectoring nozzle allocation: the closed-form kappa split of eq. (35) and a constrained QP."""
