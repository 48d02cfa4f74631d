"""Simulation studies of the paper's Section 4."""
