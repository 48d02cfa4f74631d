"""Every argument of the public API is documented (in the style of python-control's docstring test)."""
import inspect

import pytest

import allocation
import hsv_casadi
import hsv_casadi.control
import hsv_casadi.export
import sims
import trim

PACKAGES = [hsv_casadi, hsv_casadi.control, hsv_casadi.export, trim, allocation, sims]


def _public_functions():
    for pkg in PACKAGES:
        for name in getattr(pkg, "__all__", []):
            obj = getattr(pkg, name)
            if inspect.isfunction(obj):
                yield f"{pkg.__name__}.{name}", obj


@pytest.mark.parametrize("qualname, fn", list(_public_functions()))
def test_public_function_documents_every_argument(qualname, fn):
    doc = inspect.getdoc(fn) or ""
    assert doc, f"{qualname} has no docstring"
    for arg in inspect.signature(fn).parameters:
        if arg in ("self", "args", "kwargs"):
            continue
        assert arg in doc, f"{qualname}: argument {arg!r} is not documented"


def test_public_api_is_listed():
    assert len(list(_public_functions())) >= 6
