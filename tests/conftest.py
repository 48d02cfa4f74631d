import os
from pathlib import Path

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
    """Level cruise at the paper's nominal point, kappa = 0 (``trim``'s defaults)."""
    from trim import trim
    return trim(NOMINAL_V, NOMINAL_H)


@pytest.fixture(scope="session")
def case2_trim():
    """The start trim of ``paper-case2``: level cruise at the nominal point, kappa = 0.2."""
    from trim import trim
    return trim(NOMINAL_V, NOMINAL_H, 0.0, 0.2)


SLOW_TESTS = Path(__file__).with_name("slow_tests.txt")


def slow_test_names() -> set:
    """``file::function`` of the tests measured slow (tests/slow_tests.txt)."""
    lines = SLOW_TESTS.read_text().splitlines()
    return {line.strip() for line in lines if line.strip() and not line.startswith("#")}


def pytest_collection_modifyitems(config, items):
    """Mark the measured slow tests, so that ``-m "not slow"`` selects the fast subset."""
    slow = slow_test_names()
    for item in items:
        if f"{item.location[0]}::{item.originalname}" in slow:
            item.add_marker(pytest.mark.slow)
