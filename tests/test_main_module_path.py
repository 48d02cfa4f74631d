"""``python -m hsv_casadi`` drops the working folder from the import path, and only it: an entry the caller put
first that is not the working folder stays (a sys.path[0] dropped unconditionally would lose it)."""
import os
import subprocess
import sys

SCRIPT = """
import runpy, sys
sys.path.insert(0, {first!r})
{flags}
import hsv_casadi.cli.main
sys.modules["hsv_casadi.cli.main"].entry = lambda: print(repr(sys.path[0]))  # what the command would run with
runpy.run_module("hsv_casadi", run_name="__main__", alter_sys=True)
"""


def _first_entry(first: str, cwd, flags: str = "") -> str:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(first=first, flags=flags)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return eval(r.stdout.strip().splitlines()[-1])  # noqa: S307 - the repr printed above


def test_only_the_working_folder_is_dropped(tmp_path):
    other = tmp_path / "lib"
    other.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    assert _first_entry(str(other), work) == str(other)  # not the working folder: kept
    assert _first_entry(str(work), work) != str(work)  # the working folder: dropped


def test_on_a_python_without_the_safe_path_flag_the_working_folder_is_dropped_too(tmp_path):
    """Python 3.10 (requires-python >= 3.10) has no sys.flags.safe_path: that reads as the flag not set."""
    work = tmp_path / "work"
    work.mkdir()
    no_flag = ("sys.flags = type('Flags310', (), {n: getattr(sys.flags, n) for n in dir(sys.flags)"
               " if not n.startswith('_') and n != 'safe_path'})()  # as Python 3.10's: every flag but safe_path")
    assert _first_entry(str(work), work, no_flag) != str(work)
    other = tmp_path / "lib"
    other.mkdir()
    assert _first_entry(str(other), work, no_flag) == str(other)
