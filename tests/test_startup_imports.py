"""Start-up of ``hsv simulate``: the modules a whole process imports (issue 11).

Each command imports what it needs; the simulate path must leave out SciPy (its design numbers
come from :mod:`hsv_casadi.core.linalg_memo` once warm), the campaign package and the optional
heavy dependencies.  The check runs the real CLI in a fresh interpreter and lists ``sys.modules``
at exit, so an import anywhere on the path (a package ``__init__``, a module top, a function run
by the command) is caught.
"""
import os
import subprocess
import sys

import pytest

from tests.snippets import assert_snippet_prints_ok

#: Top-level modules (and packages, with their submodules) that ``hsv simulate --no-plots`` must not import (the benchmark
#: harness among them); with the paper's controller, neither the other controllers' modules nor the figures.
FORBIDDEN = ("scipy", "sims.campaign", "matplotlib", "osqp", "distributed", "control", "hsv_casadi.control.baseline",
             "hsv_casadi.control.scheduled", "hsv_casadi.control.pitch_margins", "sims.plots",
             "hsv_casadi.core.linearize", "hsv_casadi.bench")

#: Functions that build CasADi graphs: a warm process reads the controller and the trim from the build memo
#: (hsv_casadi/core/build_memo.py) and so must call none of them.
_BUILDERS = ("hsv_casadi.core.model:_vehicle_model", "trim.solver:_trim_functions", "hsv_casadi.control.loop:_loop_step")

_WRAPPER = ("import atexit, runpy, sys; "
            "atexit.register(lambda: print('\\nMODULES ' + ' '.join(sorted(sys.modules)), flush=True)); "
            "atexit.register(lambda: print('\\nBUILT ' + ' '.join(f'{b}={getattr(sys.modules[b.split(\":\")[0]], "
            "b.split(\":\")[1]).cache_info().currsize}' for b in " + repr(_BUILDERS) + " if b.split(':')[0] in sys.modules), "
            "flush=True)); "
            "sys.argv = ['hsv'] + sys.argv[1:]; runpy.run_module('hsv_casadi', run_name='__main__')")


def _simulate_run(args, out) -> tuple:
    """Run ``hsv simulate ARGS --no-plots`` (1 s flown) in a fresh interpreter; (modules at exit, graphs built)."""
    cmd = [sys.executable, "-c", _WRAPPER, "simulate", *args, "--no-plots", "--quiet", "--duration", "1",
           "--out", str(out)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (out / "histories.npz").is_file()
    lines = [line for line in res.stdout.splitlines() if line.startswith("MODULES ")]
    built = [line for line in res.stdout.splitlines() if line.startswith("BUILT ")]
    assert len(lines) == 1 and len(built) == 1, res.stdout[-2000:]
    return set(lines[0].split()[1:]), dict(item.split("=") for item in built[0].split()[1:])


def _simulate_modules(args, out) -> set:
    return _simulate_run(args, out)[0]


def _forbidden(modules: set) -> list:
    return sorted(m for m in modules if any(m == f or m.startswith(f + ".") for f in FORBIDDEN))


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """One seeded run first: it compiles the chunk if needed and stores every design number the runs use."""
    return _simulate_modules(["--seed", "5"], tmp_path_factory.mktemp("warm-up"))


@pytest.mark.parametrize("args", [["--nominal"], ["--seed", "5"], ["--corner", "3"]], ids=["nominal", "seed", "corner"])
def test_simulate_imports_no_scipy_campaign_or_optional_packages(warm, tmp_path, args):
    modules, built = _simulate_run(args, tmp_path / "out")
    assert "sims.scenarios" in modules and "casadi" in modules  # it did fly
    bad = _forbidden(modules)
    assert not bad, (f"hsv simulate {' '.join(args)} imported {bad[:10]}{' ...' if len(bad) > 10 else ''}: "
                     "keep them off the simulate path (a SciPy import: is the linalg memo off here? see "
                     "hsv_casadi/core/linalg_memo.py)")
    # Warm: the controller and the trim come from the build memo; no graph is built (the C is cached too).
    assert built and all(n == "0" for n in built.values()), built


def test_forbidden_names_match_submodules_only():
    # "control" is python-control; the project's own hsv_casadi.control must not count.
    assert _forbidden({"hsv_casadi.control", "hsv_casadi.control.loop", "sims.campaignx", "scipyx"}) == []
    assert _forbidden({"control", "scipy.linalg", "sims.campaign.run", "matplotlib.pyplot"}) == [
        "control", "matplotlib.pyplot", "scipy.linalg", "sims.campaign.run"]


def test_campaign_names_of_sims_load_on_first_use():
    code = ("import sys, sims; assert 'sims.campaign' not in sys.modules; "
            "from sims import run_campaign, CampaignSpec; import sims.campaign as c; "
            "assert run_campaign is c.run_campaign and CampaignSpec is c.CampaignSpec; "
            "assert set(sims.__all__) <= set(dir(sims)); "
            "import pytest; pytest.raises(AttributeError, getattr, sims, 'no_such_name'); print('ok')")
    assert_snippet_prints_ok(code)


def test_the_trim_commands_read_the_vehicle_without_the_simulation_layer():
    """``hsv trim`` without --study builds its vehicle from the flags alone: no module of sims/ (the study file
    reader, the scenarios) is imported."""
    cmd = [sys.executable, "-c", _WRAPPER, "trim", "--json"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith("MODULES ")]
    modules = set(line.split()[1:])
    assert "trim.solver" in modules and not sorted(m for m in modules if m == "sims" or m.startswith("sims."))
