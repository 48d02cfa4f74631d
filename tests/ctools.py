"""The C tool chain the export tests need: missing tools fail the test loudly, never skip it.

`.ci/run` installs gcc, make and cmake before the test command, so in CI a missing tool is a
broken environment, not a reason to test less.
"""
import shutil

import pytest


def require(*tools: str) -> None:
    """Fail the calling test, naming the tool, if any of ``tools`` is not on PATH."""
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.fail(f"{', '.join(missing)} not found on PATH: the C export tests need gcc, make and cmake "
                    f"(.ci/run installs them; on Debian: apt-get install gcc make cmake)", pytrace=False)


def largest_relative_difference(c_run, python_run, names) -> float:
    """Largest |C - Python| / |Python| over ``names`` (relative to 1e-9 of a signal's peak near its zeros)."""
    import numpy as np

    worst = 0.0
    for name in names:
        c, p = c_run[name], python_run[name]
        scale = np.maximum(np.abs(p), 1e-9 * max(np.abs(p).max(), 1e-300))
        worst = max(worst, float(np.max(np.abs(c - p) / scale)))
    return worst
