"""Single files: written completely or not at all, never through a link, an OS error named as the output's.

The I/O edge of every file the tool writes (:mod:`hsv_casadi.core.output_folder` builds folders on it):
:func:`new_file` / :func:`write_file` write a temporary file beside the target, created with
``O_EXCL | O_NOFOLLOW``, and rename it onto the target; a link at the target is refused; an OS
error while writing (a full disk, a read-only filesystem, no permission) is an
:class:`~hsv_casadi.core.errors.OutputLocationError` naming the path (exit 2), never a bare ``OSError``.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import IO, Iterator, Union

from .errors import InputRangeError, OutputLocationError

_NEW_FILE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


class OutputTargetError(OutputLocationError, ValueError):
    """The output cannot be written without destroying something or following a link; nothing was written."""


class OutputExistsError(OutputTargetError, FileExistsError):
    """A new file was asked for and one is there already (it is never replaced)."""


def check_path_text(path, flag: str) -> str:
    """``str(path)``; :class:`InputRangeError` for a NUL byte, which no file name can hold (the OS call would
    raise ValueError deep inside the work)."""
    text = os.fsdecode(path) if isinstance(path, bytes) else str(path)
    if "\x00" in text:
        shown = text.replace("\x00", "\\x00")
        raise InputRangeError(f"{flag} {shown}: contains a NUL byte, which no file name can hold")
    return text


# -- the I/O edge: an OS error while writing names what could not be written ----------------------
def write_error(err: OSError, what, flag: str = "--out", own: tuple = ()) -> OutputLocationError:
    """The one-line project error for ``err`` raised while writing ``what`` (a path as the user named it);
    a file name of ``err`` other than ``what`` and the writer's ``own`` temporaries is named too."""
    reason = err.strerror or str(err) or type(err).__name__
    hidden = {str(what), *map(str, own)}
    where = f" ({err.filename})" if err.filename and str(err.filename) not in hidden else ""
    return OutputLocationError(f"{flag} {what}: cannot be written: {reason}{where}; nothing was written there")


def _about(err: BaseException, *folders: Path) -> bool:
    """``err`` is an OS error on a path inside one of ``folders`` (absolute, ``..`` folded)."""
    if not isinstance(err, OSError) or isinstance(err, OutputLocationError):
        return False
    for name in (err.filename, err.filename2):
        if name is None:
            continue
        try:
            p = Path(os.path.normpath(os.path.abspath(os.fsdecode(name))))
        except (TypeError, ValueError):
            continue
        if any(p == f or f in p.parents for f in folders):
            return True
    return False


# -- single files ------------------------------------------------------------------------------
def _refuse_link(path: Path, flag: str = "--out") -> None:
    if os.path.islink(path):
        raise OutputTargetError(f"{flag} {path}: is a symbolic link (to {os.readlink(path)}); hsv never writes "
                                f"through a link: remove it or choose another name")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise OutputTargetError(f"{flag} {path}: exists and is not a regular file")


@contextlib.contextmanager
def new_file(path, mode: str = "wb", flag: str = "--out", replace: bool = True) -> Iterator[IO]:
    """Open a file that replaces ``path`` when the block ends without an error (atomic, never through a link).

    The data go to a new temporary file beside ``path`` (``O_CREAT | O_EXCL | O_NOFOLLOW``), renamed onto
    ``path`` at the end (``replace=False``: hard-linked to ``path``, which fails if anything is there);
    on an error it is removed and ``path`` is untouched.

    Raises
    ------
    OutputTargetError
        ``path`` is a symbolic link or not a regular file (:class:`OutputExistsError`: exists, with
        ``replace=False``).
    OutputLocationError
        An OS error while writing (a full disk, a read-only filesystem, no permission), naming ``path``.
    """
    path = Path(path)
    _refuse_link(path, flag)
    tmp = path.with_name(f".{path.name}.hsv-tmp-{os.getpid()}-{os.urandom(4).hex()}")
    try:
        fd = os.open(tmp, _NEW_FILE_FLAGS, 0o666)
    except OSError as err:
        raise write_error(err, path, flag, (tmp,)) from None
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        _refuse_link(path, flag)  # planted while the data were written
        if replace:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path, follow_symlinks=False)  # fails if anything is there: never replaces
            except FileExistsError:
                raise OutputExistsError(f"{flag} {path}: exists; it is never replaced") from None
            except OSError:  # no hard links on this filesystem: the check and the rename, a moment apart
                if os.path.lexists(path):
                    raise OutputExistsError(f"{flag} {path}: exists; it is never replaced") from None
                os.rename(tmp, path)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if _about(err, path.parent.absolute()) or (isinstance(err, OSError) and err.filename is None
                                                   and not isinstance(err, OutputLocationError)):
            # The block writes this file: an OS error there without a path of its own is about it.
            raise write_error(err, path, flag, (tmp,)) from None
        raise


def make_folder(path, flag: str = "--out") -> Path:
    """``mkdir -p path``, an OS error named as the output's (:func:`write_error`); return the path."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise write_error(err, path, flag) from None
    return path


def write_file(path, data: Union[bytes, str], flag: str = "--out", replace: bool = True) -> Path:
    """Write ``data`` (``str`` as UTF-8) to ``path`` through :func:`new_file`; return the path."""
    with new_file(path, "wb", flag, replace) as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)
    return Path(path)
