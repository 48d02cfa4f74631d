"""Exports of plant, controller and allocators for other tools: a standalone C99 library (``hsv export-c``)."""
from .c_library import export_c

__all__ = ["export_c"]
