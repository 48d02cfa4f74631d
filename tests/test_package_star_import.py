"""``from hsv_casadi import *`` gives the documented public API, lazy names included (issue 21, drawn mutant).

The package face exports the names of its docstring and README (the model, its constants, the
errors and the linearization); the linearization is loaded on first use (PEP 562), so without
``__all__`` a star import would silently miss ``linearize``, ``linearize_trim``, ``modal_analysis``,
``LinearModel`` and ``Mode``.  Run in a fresh interpreter so that nothing imported before changes it.
"""
import json
import subprocess
import sys

PUBLIC = {"AeroCoefficients", "HsvError", "INPUT_NAMES", "InputRangeError", "LinearModel", "Mode", "OUTPUT_NAMES",
          "STATE_NAMES", "TrimInfeasibleError", "UNCERTAINTY_BOUNDS", "UNCERTAINTY_NAMES", "VehicleModel",
          "VehicleParams", "linearize", "linearize_trim", "modal_analysis", "vehicle_model"}

_PROBE = """
import json
before = set(globals())
from hsv_casadi import *
import hsv_casadi.core.linearize as lin
names = sorted(n for n in set(globals()) - before - {"before", "lin"} if not n.startswith("_"))
print(json.dumps({"names": names, "linearize_is_the_function": linearize is lin.linearize}))
"""


def test_star_import_gives_exactly_the_public_names_and_the_lazy_ones_resolve():
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(got["names"]) == PUBLIC
    assert got["linearize_is_the_function"]


def test_star_import_of_the_results_face_gives_load_only():
    """``hsv_casadi.results`` is one function: a star import brings ``load`` and nothing of its own imports (the
    module's ``from __future__ import annotations`` would otherwise come along as ``annotations``)."""
    probe = ("import json; before = set(globals()); from hsv_casadi.results import *; "
             "print(json.dumps(sorted(set(globals()) - before - {'before'})))")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == ["load"]
