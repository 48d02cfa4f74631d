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
