"""Results as labelled data: ``hsv_casadi.results.load(path)``.

A run folder gives an ``xarray.Dataset`` (time coordinate, every logged signal with ``units`` and
``long_name``, the study as attributes), a campaign a ``pandas.DataFrame`` of its table.  The
implementation is :mod:`sims.results` (it reads the simulation layer's files); this module stands
in the top layer beside the command line (the ``layers`` contract in pyproject.toml) and imports
it only when called, so ``import hsv_casadi`` stays the model core.  Needs the ``analysis`` extra.
"""
from __future__ import annotations


def load(path):
    """A run folder as an ``xarray.Dataset``, a campaign as a ``pandas.DataFrame`` (:func:`sims.results.load`).

    Parameters
    ----------
    path : path
        A run folder, a campaign folder, a ``campaign.npz``, a ``runs.csv`` or a ``histories.nc``.
    """
    from sims.results import load as _load

    return _load(path)


__all__ = ["load"]
