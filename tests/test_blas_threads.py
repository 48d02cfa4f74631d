"""hsv-casadi asks for one BLAS thread unless the user chose otherwise (small matrices: the pool only costs time)."""
import os
import subprocess
import sys

import pytest

_PRINT = "print(os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('MKL_NUM_THREADS'))"


@pytest.mark.parametrize("order, preset, expected", [
    ("hsv_casadi, numpy", None, "1 1"),
    ("hsv_casadi, numpy", "3", "3 1"),  # the user's choice is kept
    ("numpy, hsv_casadi", None, "None None"),  # too late for OpenBLAS: left alone, so the variable tells what runs
])
def test_one_blas_thread_by_default_and_the_users_choice_kept(order, preset, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    out = subprocess.run([sys.executable, "-c", f"import os, {order}; {_PRINT}"], env=env, capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == expected.split()
