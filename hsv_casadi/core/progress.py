"""Progress reporting for long work (simulations, trim maps)."""
from __future__ import annotations

import sys
import time
from typing import Callable


def text_progress(label: str, stream=None) -> Callable[[int, int], None]:
    """A progress bar on stderr: redrawn in place every 2 % on a terminal, a line every 25 % otherwise (logs)."""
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
        bar = f"{label} [{'#' * filled}{'.' * (30 - filled)}] {pct:3d}% {elapsed:5.1f} s"
        stream.write(("\r" + bar + ("\n" if done >= total else "")) if tty else bar + "\n")
        stream.flush()
    return report
