"""hsv-casadi asks for one BLAS thread unless the user chose otherwise (small matrices: the pool only costs time)."""
import os
import subprocess
import sys

import pytest

_PROBE = "import os, hsv_casadi, numpy; print(os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('MKL_NUM_THREADS'))"


@pytest.mark.parametrize("preset, expected", [(None, "1 1"), ("3", "3 1")])
def test_one_blas_thread_by_default_and_the_users_choice_kept(preset, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == expected.split()
