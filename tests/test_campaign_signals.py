"""A campaign stopped by the user (Ctrl-C) or by the system (a worker killed) says so in one line, with
the command that resumes it; the resumed campaign reuses the saved runs."""
import json
import os
import shlex
import signal
import subprocess
import time
from pathlib import Path

from .test_cli_entry_points import _hsv_script
from .test_safe_paths import _alive, _children, _env

#: Enough runs (one per batch) that the campaign is still running when the test intervenes.
ARGV = ["montecarlo", "--runs", "24", "--duration", "400", "--workers", "2", "--batch", "1", "--no-plots", "--quiet"]


def _interactive_signals() -> None:
    # A terminal's foreground job has SIGINT at its default; a job started with '&' from a script (CI, nohup)
    # inherits it ignored, and Python then installs no KeyboardInterrupt handler at all: start as in a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(out: Path, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([_hsv_script(), *ARGV, "--out", str(out)], cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_interactive_signals)


def _wait_for_saved_runs(p: subprocess.Popen, out: Path, n: int = 1, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if len(list((out / "runs").glob("*.json"))) >= n:
            return
        assert p.poll() is None, p.communicate()
        time.sleep(0.1)
    raise AssertionError("no run was saved in time")


def _workers(pid: int) -> set:
    return {c for c in _children(pid)
            if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode(errors="replace")}


def _messages(err: str) -> list:
    """stderr without the compile notes a cold cache prints (progress, not a message about the outcome)."""
    return [line for line in err.splitlines() if not line.startswith("hsv: compiling ")]


def _resume(err_line: str) -> list:
    assert "resume with: " in err_line, err_line
    return shlex.split(err_line.split("resume with: ", 1)[1])


def _finish(command: list, cwd: Path) -> dict:
    assert command[0] == "hsv" and command[1:len(ARGV) + 1] == ARGV, command
    r = subprocess.run([_hsv_script(), *command[1:]], cwd=cwd, env=_env(), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads((Path(command[command.index("--out") + 1]) / "timing.json").read_text())


def _stop_midway(out: Path, cwd: Path, stop, timeout: float) -> tuple:
    """Start the campaign, call ``stop(pid, workers)`` once a run is saved; (exit code, stderr, workers)."""
    p = _start(out, cwd)
    try:
        _wait_for_saved_runs(p, out)
        workers = _workers(p.pid)
        assert workers, "no worker process found under /proc"
        stop(p.pid, workers)
        _, err = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    return p.returncode, err, workers


def test_ctrl_c_stops_the_workers_quietly_with_the_resume_command(tmp_path):
    out = tmp_path / "mc"
    # What Ctrl-C in a terminal does: SIGINT to the whole foreground group.
    code, err, workers = _stop_midway(out, tmp_path, lambda pid, _: os.killpg(pid, signal.SIGINT), 60)
    assert code == 130, err
    lines = _messages(err)
    assert len(lines) == 1 and "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert lines[0].startswith("hsv montecarlo: interrupted; ") and " runs saved in " in lines[0], err
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)], "workers outlived the interrupted campaign"
    saved = len(list((out / "runs").glob("*.json")))
    timing = _finish(_resume(lines[0]), tmp_path)
    assert timing["skipped"] == saved and timing["skipped"] + timing["computed"] == 24


def test_a_killed_worker_gives_one_line_with_the_resume_command(tmp_path):
    out = tmp_path / "mc"
    # What the out-of-memory killer does: one worker gone.
    code, err, _ = _stop_midway(out, tmp_path, lambda pid, workers: os.kill(min(workers), signal.SIGKILL), 120)
    assert code == 2, err
    lines = _messages(err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("hsv montecarlo: error: a worker process ended "), err  # during or between runs
    timing = _finish(_resume(lines[0]), tmp_path)
    assert timing["skipped"] >= 1 and timing["skipped"] + timing["computed"] == 24
