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


def _children(pid: int) -> set:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return set()
    return {int(x) for x in text.split()}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_campaign_workers_end_soon_after_their_parent_is_killed(tmp_path):
    import signal
    import time
    p = subprocess.Popen([_hsv_script(), "montecarlo", "--runs", "8", "--duration", "400", "--workers", "2",
                          "--no-plots", "--quiet", "--out", str(tmp_path / "mc")], cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        workers: set = set()
        while time.monotonic() < deadline and len(workers) < 2:
            workers = {c for c in _children(p.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode(
                errors="replace")} if _alive(p.pid) else set()
            time.sleep(0.2)
        assert len(workers) >= 2, "the workers did not start"
        time.sleep(2.0)  # past their initializer
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        killed = time.monotonic()
        while any(_alive(w) for w in workers) and time.monotonic() - killed < 10:
            time.sleep(0.1)
        left = [w for w in workers if _alive(w)]
        assert not left and time.monotonic() - killed < 5.0, f"workers {left} outlived their parent"
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except OSError:
            pass


def test_an_ascii_console_gets_the_whole_summary(tmp_path):
    env = {**_env(), "PYTHONIOENCODING": "ascii"}
    r = subprocess.run([_hsv_script(), "montecarlo", "--runs", "1", "--duration", "0.2", "--workers", "1",
                        "--no-plots", "--out", str(tmp_path / "mc")], cwd=tmp_path, env=env,
                       capture_output=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = r.stdout.decode("ascii")  # nothing but ASCII reached the console
    assert "max |\\u03b3\\u2212\\u03b3_r| [deg]" in out and "failing runs: 0 of 1" in out
