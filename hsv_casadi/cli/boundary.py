"""The CLI's one error boundary: what a failure looks like to the user, and the exit code it gives.

Exit codes: 0 success; 1 the command ran and its check failed (the command returns it); 2 bad input
or environment (one line ``hsv <command>: error: ...`` on stderr); 3 an internal error (one line, the
traceback written to a file, or shown with ``--debug``); 130 interrupted (Ctrl-C); 141 stdout closed
early (``hsv linearize | head -1``), silently.

Errors are classified where they are raised, not here by their Python type: exit 2 is given only to
the project's own error types (:class:`~hsv_casadi.core.errors.HsvError`), which the validators and
the I/O edge (the output writer, the readers of study and campaign files, the cache folder) raise
with a message naming the value or path.  Any other exception -- a ``ValueError`` or ``OSError`` from
deep inside a library, a lost worker pool, ``MemoryError`` -- is a failure the user did not cause,
or one no check anticipated: exit 3 with the traceback kept.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import traceback
import warnings
from typing import Callable, Optional

import numpy as np

from hsv_casadi.core.errors import HsvError

EXIT_OK, EXIT_CHECK_FAILED, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE

#: Failures the user can fix (input, environment, files): one line, exit 2.  ValueError and KeyError
#: stay here because library validators raise them with a message meant for the user.
EXPECTED = (HsvError,)


class CommandLineError(Exception):
    """An argparse usage error, raised instead of argparse's print-usage-and-exit so it is one line."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line (``PROG: error: ...``), exit 2."""

    def error(self, message: str):
        raise CommandLineError(self.prog, f"{message} (see {self.prog} --help)")


def _one_line(err: BaseException) -> tuple[str, str]:
    """(first line of the message, the full message) of an exception."""
    msg = err.args[0] if isinstance(err, KeyError) and err.args else err
    text = str(msg) or type(err).__name__
    if isinstance(err, MemoryError):
        text = "out of memory" + (f" ({text})" if text != "MemoryError" else "")
    lines = [line for line in text.splitlines() if line.strip()] or [text]
    return lines[0], text


def _write_report(prefix: str, text: str) -> Optional[str]:
    """Write ``text`` to a new file in the temp folder; its path, or None if that fails too."""
    try:
        fd, path = tempfile.mkstemp(prefix=f"hsv-{prefix}-{time.strftime('%Y%m%d-%H%M%S')}-", suffix=".txt")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        return path
    except OSError:
        return None


def _silence_stdout() -> None:
    """After EPIPE: point fd 1 at /dev/null so the interpreter's final flush cannot complain."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # in-process callers (tests) have no real fd 1
        pass


def run_guarded(parse: Callable[[], argparse.Namespace], debug: bool) -> int:
    """Parse and run one command inside the error boundary; return its exit code (see module doc)."""
    command = "hsv"
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # Numeric warnings (NumPy overflow, CasADi FutureWarnings) are not messages for the user:
            # a result that matters is checked (NaN, divergence, residual) and reported as such.
            warnings.simplefilter("ignore")
            args = parse()
            command = f"hsv {args.command}"
            code = args.func(args)
            sys.stdout.flush()  # surface EPIPE here, inside the boundary
        return EXIT_OK if code is None else int(code)
    except CommandLineError as err:
        print(f"{err.prog}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as err:  # --help / --version
        return err.code if isinstance(err.code, int) else (0 if err.code is None else EXIT_USAGE)
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except EXPECTED as err:
        first, full = _one_line(err)
        where = ""
        if full != first:
            path = _write_report("error", full + "\n")
            where = f" (full message in {path})" if path else ""
        print(f"{command}: error: {first}{where}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as err:  # a bug: one line, the traceback kept for the report
        report = "".join(traceback.format_exception(err))
        if debug:
            sys.stderr.write(report)
            where = ""
        else:
            path = _write_report("traceback", report)
            where = f"; traceback in {path}" if path else ""
        print(f"{command}: internal error: {type(err).__name__}: {_one_line(err)[0]}{where} "
              f"(rerun with --debug to show it; please report it)", file=sys.stderr)
        return EXIT_INTERNAL
