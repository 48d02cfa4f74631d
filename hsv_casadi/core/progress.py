"""Progress reporting for long work (simulations, trim maps, Monte Carlo campaigns)."""
from __future__ import annotations

import sys
import time
from typing import Callable, Optional


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def text_progress(label: str, stream=None, unit: Optional[str] = None, start: int = 0) -> Callable[[int, int], None]:
    """A progress bar on stderr: redrawn in place every 2 % on a terminal, a line every 25 % otherwise (logs).

    Parameters
    ----------
    label : str
        Text before the bar.
    stream : file, optional
        Where to write (default ``sys.stderr``).
    unit : str, optional
        Name of the counted items (e.g. ``"runs"``): the bar then shows ``done/total unit``, the
        rate of this session and the time left.
    start : int
        Items already done before this session (a resumed campaign): left out of the rate.
    """
    stream = stream or sys.stderr
    tty = hasattr(stream, "isatty") and stream.isatty()
    step = 2 if tty else 25
    state = {"last": -1, "t0": time.perf_counter()}

    def report(done: int, total: int) -> None:
        pct = int(100 * done / total)
        if pct // step == state["last"] and done < total:
            return
        state["last"] = pct // step
        filled = pct * 30 // 100
        elapsed = time.perf_counter() - state["t0"]
        bar = f"{label} [{'#' * filled}{'.' * (30 - filled)}] {pct:3d}%"
        if unit is None:
            bar += f" {elapsed:5.1f} s"
        else:
            rate = (done - start) / elapsed if elapsed > 0 and done > start else 0.0
            eta = _clock((total - done) / rate) if rate > 0 else "?"
            bar += f" {done}/{total} {unit}  {rate:.3g} {unit}/s  ETA {eta}  elapsed {_clock(elapsed)}"
        stream.write(("\r" + bar + ("\n" if done >= total else "")) if tty else bar + "\n")
        stream.flush()
    return report
