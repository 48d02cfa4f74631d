"""`hsv`, `python -m hsv_casadi` and `python -m hsv_casadi.cli` are one CLI: same output, same exit code."""
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

import hsv_casadi

ROOT = Path(__file__).resolve().parents[1]
HSV_SCRIPT = Path(sys.executable).parent / "hsv"
ENTRY_POINTS = {"hsv script": [str(HSV_SCRIPT)], "python -m hsv_casadi": [sys.executable, "-m", "hsv_casadi"],
                "python -m hsv_casadi.cli": [sys.executable, "-m", "hsv_casadi.cli"]}


def _run(argv):
    return subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, timeout=600)


def test_console_script_is_installed():
    # Fail, not skip: a missing `hsv` script means the package was not installed as documented.
    assert HSV_SCRIPT.is_file(), f"{HSV_SCRIPT} missing: run pip install -e '.[test]'"


def test_version_is_the_package_metadata():
    pyproject = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.M).group(1)
    assert hsv_casadi.__version__ == metadata.version("hsv-casadi") == pyproject


@pytest.mark.parametrize("args", [["--version"], ["trim", "--json"], ["trim", "--kappa", "2"]],
                         ids=["version", "trim-json", "bad-input"])
def test_entry_points_agree(args):
    results = {name: _run(cmd + args) for name, cmd in ENTRY_POINTS.items()}
    first = results["python -m hsv_casadi.cli"]
    for name, res in results.items():
        assert (res.returncode, res.stdout, res.stderr) == (first.returncode, first.stdout, first.stderr), name
    if args == ["--version"]:
        assert first.returncode == 0 and first.stdout == f"hsv-casadi {hsv_casadi.__version__}\n"
    elif args[-1] == "--json":
        assert first.returncode == 0 and first.stdout.startswith('{"alpha": ')
    else:
        assert first.returncode == 2 and first.stdout == "" and "kappa = 2 is outside" in first.stderr
