"""Exports of plant, controller and allocators for other tools: a standalone C99 library (``hsv export-c``)
and FMI 2.0 co-simulation FMUs (``hsv export-fmu``)."""
from .c_library import export_c
from .fmu import export_fmus

__all__ = ["export_c", "export_fmus"]
