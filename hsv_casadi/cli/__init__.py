"""The ``hsv`` command line and benchmarks (the top layer: it may import every other)."""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
