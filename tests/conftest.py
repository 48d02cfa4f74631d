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
COMPILER_TESTS = Path(__file__).with_name("compiler_tests.txt")


def _listed(path: Path) -> set:
    lines = path.read_text().splitlines()
    return {line.strip() for line in lines if line.strip() and not line.startswith("#")}


def slow_test_names() -> set:
    """``file::function`` of the tests measured slow (tests/slow_tests.txt)."""
    return _listed(SLOW_TESTS)


def compiler_test_names() -> set:
    """``file::function`` of the tests measured to fail without a C compiler (tests/compiler_tests.txt)."""
    return _listed(COMPILER_TESTS)


def pytest_collection_modifyitems(config, items):
    """Mark the measured slow tests (``-m "not slow"`` selects the fast subset) and those that need a C
    compiler (``-m "not needs_compiler"`` is what a machine without one can run)."""
    slow, compiler = slow_test_names(), compiler_test_names()
    for item in items:
        name = f"{item.location[0]}::{item.originalname}"
        if name in slow:
            item.add_marker(pytest.mark.slow)
        if name in compiler:
            item.add_marker(pytest.mark.needs_compiler)
