"""What ``hsv bench`` and its interleaved acceptance time, each defined once: the reference loops, the
whole ``hsv simulate`` process (as this environment runs it, or with the bytecode cache on) and a campaign."""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

from .numpy_reference import time_numpy_loop
from .python_reference import time_python_loop

#: The reference loops: key -> (what it is, timer of a nominal paper-case2 flight of ``seconds``).
REFERENCE_LOOPS = {
    "numpy_handwritten_reference": ("hand-written NumPy loop", time_numpy_loop),  # the requirement's "plain numpy RK4"
    "numpy_reference": ("NumPy-scalar loop", lambda seconds: time_python_loop(seconds, numpy=True)),
    "python_reference": ("Python-float loop", lambda seconds: time_python_loop(seconds, numpy=False)),  # strictest
}


def best_reference(key: str, seconds: float, repeats: int) -> dict:
    """The fastest of ``repeats`` flights of ``seconds`` with reference loop ``key`` (its timer's dict)."""
    timer = REFERENCE_LOOPS[key][1]
    return min((timer(seconds) for _ in range(max(1, repeats))), key=lambda r: r["wall_time_s"])


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def best_process(cmd, repeats: int, env: Optional[dict] = None) -> dict:
    """Best wall time and best CPU time (user + system, load-robust) of running ``cmd``."""
    walls, cpus = [], []
    for _ in range(max(1, repeats)):
        c0, t0 = _children_cpu(), time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        walls.append(time.perf_counter() - t0)
        cpus.append(_children_cpu() - c0)
    return {"wall_time_s": min(walls), "cpu_time_s": min(cpus)}


def simulate_command(nominal: bool = True) -> list:
    """``hsv simulate [--nominal] --no-plots --quiet`` as a fresh process, into a scratch folder."""
    folder = Path(os.environ.get("TMPDIR", "/tmp")) / "hsv-bench-simulate"
    return [sys.executable, "-m", "hsv_casadi.cli", "simulate", *(["--nominal"] if nominal else []), "--no-plots",
            "--quiet", "--out", str(folder)]


def bytecode_env() -> dict:
    """This environment with Python's bytecode cache on (a user's default; some sandboxes set
    PYTHONDONTWRITEBYTECODE, and every process then recompiles the project's modules); the .pyc files
    go to a folder of their own, not beside the sources."""
    return {**{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"},
            "PYTHONPYCACHEPREFIX": str(Path(os.environ.get("TMPDIR", "/tmp")) / "hsv-bench-pycache")}


def time_campaign(runs: int, workers: int) -> dict:
    """Wall and CPU time (workers and this process) of a ``runs``-run paper-case2 campaign, and its warm-up."""
    from sims.campaign import CampaignSpec, run_campaign  # noqa: PLC0415 - only when a campaign is timed

    with tempfile.TemporaryDirectory() as tmp:
        c0, p0, t0 = _children_cpu(), time.process_time(), time.perf_counter()
        outcome = run_campaign(CampaignSpec(runs=runs, seed=1), tmp, workers=workers, progress=False, plots=False)
        wall = time.perf_counter() - t0
        cpu = _children_cpu() - c0 + time.process_time() - p0  # workers (reaped at shutdown) + this process
        warm = json.loads(outcome.timing_path.read_text())["warm_up_s"]
    return {"wall_time_s": wall, "cpu_time_s": cpu, "warm_up_s": warm}
