"""Run a Python snippet in a fresh interpreter (what a new process imports and sees)."""
import subprocess
import sys


def assert_snippet_prints_ok(code: str) -> None:
    """Run ``code`` with this interpreter in a new process; it must exit 0 and print exactly ``ok``."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]
