"""Figures: matplotlib on the non-interactive Agg backend, and one way to save a figure."""
from __future__ import annotations

from pathlib import Path

from .output_folder import make_folder, new_file


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend, imported on first use (it costs ~0.3 s of start-up)."""
    import matplotlib  # noqa: PLC0415 - start-up time: only commands that draw pay for it
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    return plt


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG by extension), creating the folder, and close it; returns the path.

    The file is replaced atomically and never through a link (:func:`hsv_casadi.core.output_file.new_file`).
    """
    path = Path(path)
    try:
        make_folder(path.parent)
        with new_file(path) as f:  # rendered straight into the new file: a full disk there names it
            fig.savefig(f, format=path.suffix.lstrip(".").lower() or "png", dpi=dpi)
    finally:
        pyplot().close(fig)
    return path
