"""The script's fast exit: nothing is lost (buffered output, exit code) and it steps aside when an exit handler exists."""
import json
import subprocess
import sys

_RUN = "import sys; sys.argv = ['hsv'] + {argv!r}; {prelude}; from hsv_casadi.cli.main import entry; entry()"


def _entry(argv, prelude="pass"):
    return subprocess.run([sys.executable, "-c", _RUN.format(argv=argv, prelude=prelude)], capture_output=True,
                          text=True, timeout=300)


def test_fast_exit_keeps_the_exit_code_and_all_buffered_output():
    res = _entry(["trim", "--json"])
    assert res.returncode == 0 and abs(json.loads(res.stdout)["residual"]) < 1e-9  # whole JSON, flushed
    bad = _entry(["trim", "--V", "2000", "--h", "60000"])
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith("hsv trim: error: trim throttle")


def test_a_registered_exit_handler_gets_the_normal_exit():
    """Something that needs finalization (here an atexit handler) is never skipped."""
    res = _entry(["trim", "--json"], prelude="import atexit; atexit.register(lambda: print('handler ran'))")
    assert res.returncode == 0 and res.stdout.rstrip().endswith("handler ran")
