"""Package names imported from their submodules on first use (PEP 562): each command loads only what it runs.

``hsv simulate`` with the paper's controller needs neither the baseline nor ``l1-scheduled`` nor
python-control's margins; a package ``__init__`` that imported them all would cost every process
their import (a few ms each, mostly creating their dataclasses).
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable[[str], object], Callable[[], list]]:
    """``(__getattr__, __dir__)`` for ``package``, whose public ``exports`` map a name to the submodule defining it.

    A name is imported on first access and then bound in the package (later accesses are plain
    attribute reads).  A name must not equal a submodule's own name: importing that submodule
    would bind the module instead.  A submodule's name is imported on access too, as an eager
    ``__init__`` left it bound (``import hsv_casadi.control as c; c.design``).

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping of str to str
        Public name -> submodule (relative, e.g. ``"baseline"``).
    """
    clash = sorted(n for n, sub in exports.items() if n == sub)
    if clash:
        raise ValueError(f"{package}: lazy names {clash} equal their submodule's name")

    def __getattr__(name: str):
        sub = exports.get(name)
        if sub is None:
            if not name.startswith("_") and importlib.util.find_spec(f"{package}.{name}") is not None:
                return importlib.import_module(f"{package}.{name}")  # binds itself in the package
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{sub}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list:
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
