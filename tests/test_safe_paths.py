"""No code from the working folder: ``python -m hsv_casadi`` and campaign workers import this package's modules."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .test_cli_entry_points import _hsv_script

SHADOW = "import pathlib; pathlib.Path(__file__).with_name('RAN-' + pathlib.Path(__file__).stem).write_text('x')\n"


def _env():
    env = dict(os.environ)
    env.pop("PYTHONSAFEPATH", None)
    return env


@pytest.mark.parametrize("module", ["hsv_casadi", "hsv_casadi.cli"])
def test_python_m_does_not_import_a_users_module_from_the_working_folder(module, tmp_path):
    for name in ("trim", "sims", "allocation"):
        (tmp_path / f"{name}.py").write_text(SHADOW)
    r = subprocess.run([sys.executable, "-m", module, "trim", "--json"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert not list(tmp_path.glob("RAN-*")), "a module of the working folder ran"
    assert '"alpha"' in r.stdout


def test_campaign_workers_do_not_import_a_users_module_from_the_working_folder(tmp_path):
    (tmp_path / "multiprocessing.py").write_text(SHADOW)  # what a spawned worker imports first
    (tmp_path / "trim.py").write_text(SHADOW)
    r = subprocess.run([_hsv_script(), "montecarlo", "--runs", "2", "--duration", "0.2", "--workers", "2",
                        "--no-plots", "--quiet", "--out", str(tmp_path / "mc")], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert not list(tmp_path.glob("RAN-*")), "a module of the working folder ran in a worker"
    assert (tmp_path / "mc" / "campaign.npz").exists()
    assert "PYTHONSAFEPATH" not in os.environ
