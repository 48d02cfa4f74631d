"""The compiled flight's inline fmax/fmin give the C library's results bit for bit, special values included."""
import ctypes
import ctypes.util
import itertools
import math
import struct

import pytest

from hsv_casadi.core.codegen import run_compiler
from sims.driver import PRELUDE

SPECIAL = [0.0, -0.0, 1.0, -1.0, 2.5, -2.5, 5e-324, -5e-324, 1.7976931348623157e308, math.inf, -math.inf,
           math.nan, -math.nan, 0.2, 0.20000000000000004]


def _bits(v: float) -> bytes:
    return struct.pack("<d", v)


@pytest.fixture(scope="module")
def inline(tmp_path_factory):
    folder = tmp_path_factory.mktemp("prelude")
    (folder / "t.c").write_text(PRELUDE.read_text() + "double t_fmax(double x, double y) { return fmax(x, y); }\n"
                                "double t_fmin(double x, double y) { return fmin(x, y); }\n")
    run_compiler(["gcc", "-O3", "-fPIC", "-shared", str(folder / "t.c"), "-o", str(folder / "t.so")], "prelude test")
    lib = ctypes.CDLL(str(folder / "t.so"))
    return lib


@pytest.mark.parametrize("name", ["fmax", "fmin"])
def test_inline_fmax_fmin_equal_libm_bit_for_bit(inline, name):
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    ours, theirs = getattr(inline, f"t_{name}"), getattr(libm, name)
    for f in (ours, theirs):
        f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
    for x, y in itertools.product(SPECIAL, repeat=2):
        assert _bits(ours(x, y)) == _bits(theirs(x, y)), (name, x, y)
