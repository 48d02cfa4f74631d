"""The ``hsv`` command line (the top layer: it may import every other; ``hsv bench`` runs :mod:`hsv_casadi.bench`)."""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
