import os

import pytest
from hypothesis import HealthCheck, settings

# Deterministic property tests: fixed example database off and derandomized.
settings.register_profile("ci", derandomize=True, database=None, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

NOMINAL_V = 4590.28
NOMINAL_H = 33528.0


@pytest.fixture(scope="session")
def nominal_trim():
    from trim import trim
    return trim(NOMINAL_V, NOMINAL_H)
