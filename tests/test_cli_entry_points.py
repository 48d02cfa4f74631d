"""Both entry points: the installed ``hsv`` console script and ``python -m hsv_casadi.cli``.

Each argument list is run through both; exit codes and the last stderr line must agree (the
``CliError`` identity bug made ``python -m`` print a traceback for ``montecarlo --set``).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def _hsv_script() -> str:
    # The venv's own script first (the one this interpreter's package installed), then PATH.
    local = Path(sys.executable).parent / "hsv"
    found = str(local) if local.exists() else shutil.which("hsv")
    if not found:
        pytest.fail("the 'hsv' console script is not installed next to this interpreter nor on PATH "
                    "(pip install -e . creates it)")
    return found


def _run(cmd, cwd):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


CASES = {
    "trim-json": (["trim", "--json"], 0, None),
    "bad-set": (["trim", "--set", "wingspan=1"], 2, "hsv trim: error: --set: unknown vehicle parameter 'wingspan'"),
    "montecarlo-bad-set": (["montecarlo", "--set", "wingspan=1"], 2,
                           "hsv montecarlo: error: --set: unknown vehicle parameter 'wingspan'"),
    "duration-zero": (["simulate", "--duration", "0", "--no-plots", "--quiet"], 2,
                      "hsv simulate: error: --duration must be in (0, 1e5] s, got 0"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_console_script_and_python_m_agree(case, tmp_path):
    argv, code, stderr_start = CASES[case]
    script = _run([_hsv_script()] + argv, tmp_path)
    module = _run([sys.executable, "-m", "hsv_casadi.cli"] + argv, tmp_path)
    for r in (script, module):
        assert r.returncode == code, r.stderr
        assert "Traceback" not in r.stderr
    if stderr_start is None:
        a, b = json.loads(script.stdout), json.loads(module.stdout)
        assert a == b and abs(a["residual"]) < 1e-9
    else:
        last = [r.stderr.strip().splitlines()[-1] for r in (script, module)]
        assert last[0] == last[1] and last[0].startswith(stderr_start)
        assert not list(tmp_path.iterdir())  # a usage error writes nothing


def test_trim_flags_reach_the_solver_in_si_units(capsys):
    """--gamma-deg is converted to radians and --V, --h, --kappa are passed as given."""
    import math

    from hsv_casadi.cli import main
    from trim import trim
    assert main(["trim", "--json", "--V", "4200", "--h", "31000", "--gamma-deg", "1.5", "--kappa", "0.4"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = trim(4200.0, 31000.0, math.radians(1.5), 0.4).to_dict()
    for key in ("alpha", "beta", "delta_e", "phi", "theta"):
        assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
    assert got["theta"] - got["alpha"] == pytest.approx(math.radians(1.5), abs=1e-12)
