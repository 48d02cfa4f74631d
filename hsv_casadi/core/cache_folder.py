"""The one place that opens the per-user cache folder, and the trust rules every entry is read under.

The compiled libraries (:mod:`hsv_casadi.core.codegen`), the SciPy memo
(:mod:`hsv_casadi.core.linalg_memo`) and the build memo (:mod:`hsv_casadi.core.build_memo`) hold
files that are loaded as code (a shared library runs its constructors, a pickle runs what it names)
or trusted as numbers.  So, before anything is read from it:

* the cache folder and every parent this package creates are made with mode 0700;
* the cache folder must be a folder owned by the current user (``os.getuid()``) and writable by
  nobody else (no group or other write bit); a link to it is followed only if the link belongs to
  the user (or root), and the folder it names is checked, not the link;
* every folder above it must not be writable by group or others unless it has the sticky bit
  (``/tmp``): else another user could swap the cache folder between the check and the use;
* every entry folder (``keys/``, ``linalg/``, ``objects/``, ``<name>-<hash>/``) obeys the same rules
  as the cache folder, and is never a link;
* every entry file is opened without following links (``O_NOFOLLOW``) and must be a regular file
  owned by the user.

A folder that breaks a rule is refused with :class:`~hsv_casadi.core.errors.UntrustedCacheError`
(one line naming the folder and the fix; the command line exits 2).  A cache folder that cannot be
created at all (a file in the way, no permission) raises ``OSError``: the memos are then off and
the compiler says where it cannot write.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Optional

from .errors import UntrustedCacheError

#: Environment variable that overrides the cache folder.
CACHE_ENV = "HSV_CACHE_DIR"

_OTHERS_WRITE = stat.S_IWGRP | stat.S_IWOTH


def open_root(path) -> Path:
    """The cache folder ``path``, created (mode 0700, with its missing parents) and checked; its real path.

    Raises :class:`~hsv_casadi.core.errors.UntrustedCacheError` for a folder that is not the user's own
    (see the module docstring) and ``OSError`` for one that cannot be created or is not a folder.

    Parameters
    ----------
    path : path-like
        The cache folder (:func:`hsv_casadi.core.codegen.default_cache_dir` or an option).
    """
    path = Path(os.path.abspath(os.fspath(path)))  # abspath does not follow links
    _check_links(path)
    _make_folders(path)
    real = Path(os.path.realpath(path))
    _check_links(real)  # the folder may have been replaced by a link since
    _check_folder(real, "cache folder")
    for parent in real.parents:
        st = os.stat(parent)
        if st.st_mode & _OTHERS_WRITE and not st.st_mode & stat.S_ISVTX:
            raise UntrustedCacheError(
                f"folder {parent} above the cache folder {real} is writable by {_who(st.st_mode)} "
                f"(mode {stat.S_IMODE(st.st_mode):04o}); use a cache folder of your own or set {CACHE_ENV}")
    return real


def entry_folder(root: Path, name: str, create: bool = False) -> Optional[Path]:
    """``root/name``, an entry folder of the (opened) cache folder, checked; None if it does not exist.

    Parameters
    ----------
    root : path
        The cache folder, as :func:`open_root` returns it.
    name : str
        The entry folder's name (one path component).
    create : bool
        Create it (mode 0700) if it is missing.
    """
    if not name or os.sep in name or name in (".", ".."):
        raise ValueError(f"not a cache entry folder name: {name!r}")
    folder = Path(root) / name
    if create:
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
    try:
        _check_folder(folder, "cache entry folder")
    except FileNotFoundError:
        return None
    return folder


def read_entry(path: Path) -> Optional[bytes]:
    """The bytes of the entry file ``path``, or None if it is missing, a link or not a regular file.

    Raises :class:`~hsv_casadi.core.errors.UntrustedCacheError` for a file owned by another user.

    Parameters
    ----------
    path : path
        A file in an entry folder :func:`entry_folder` checked.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0))
    except OSError:  # missing, a link (ELOOP), unreadable: not an entry
        return None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            return None
        if st.st_uid != os.getuid():
            raise UntrustedCacheError(f"cache entry {path} is owned by uid {st.st_uid}, not by you "
                                      f"(uid {os.getuid()}); remove it, or set {CACHE_ENV} to a folder of your own")
        return f.read()


def _who(mode: int) -> str:
    return " and ".join(w for w, bit in (("group", stat.S_IWGRP), ("others", stat.S_IWOTH)) if mode & bit)


def _check_folder(folder: Path, what: str) -> None:
    st = os.lstat(folder)  # FileNotFoundError if missing
    if stat.S_ISLNK(st.st_mode):
        raise UntrustedCacheError(f"{what} {folder} is a link; use a folder of your own or set {CACHE_ENV}")
    if not stat.S_ISDIR(st.st_mode):
        raise NotADirectoryError(20, f"{what} {folder} is not a folder")
    uid = os.getuid()
    if st.st_uid != uid:
        raise UntrustedCacheError(f"{what} {folder} is owned by uid {st.st_uid}, not by you (uid {uid}); "
                                  f"use a folder of your own or set {CACHE_ENV}")
    if st.st_mode & _OTHERS_WRITE:
        raise UntrustedCacheError(f"{what} {folder} is writable by {_who(st.st_mode)} "
                                  f"(mode {stat.S_IMODE(st.st_mode):04o}); use a folder of your own "
                                  f"(chmod 700 {folder}) or set {CACHE_ENV}")


def _check_links(path: Path) -> None:
    """Refuse a link on the way to ``path`` that belongs to another user (it could be pointed anywhere)."""
    uid = os.getuid()
    for p in (*reversed(path.parents), path):
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            return  # the rest is created by us
        if stat.S_ISLNK(st.st_mode) and st.st_uid not in (uid, 0):
            where = "is a link" if p == path else f"goes through the link {p}"
            raise UntrustedCacheError(f"cache folder {path} {where} owned by uid {st.st_uid}, not by you "
                                      f"(uid {uid}); use a folder of your own or set {CACHE_ENV}")


def _make_folders(path: Path) -> None:
    """Create ``path`` and its missing parents, each with mode 0700 (an existing one is left as it is)."""
    missing = []
    p = path
    while not os.path.lexists(p):
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    for p in reversed(missing):
        try:
            os.mkdir(p, 0o700)
        except FileExistsError:
            pass
