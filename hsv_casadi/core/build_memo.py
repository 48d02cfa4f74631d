"""Objects that deterministic code builds (the controllers' CasADi graphs), memoized on disk across processes.

Building the L1 controller's SX graphs costs 25-45 ms of every ``hsv simulate`` (``l1-scheduled``
much more: 25 trims for its schedule), and every run of the same settings builds the very same
graphs.  :func:`memoized_build` stores the built object (pickled: CasADi Functions pickle through
their exact binary serialization) under a key hashing

* the caller's ``parts`` (:func:`exact_text` of the settings, vehicle constants...),
* every source file of the packages that build it (``roots``),
* the CasADi and Python versions, and
* :func:`~hsv_casadi.core.linalg_memo.library_identity` (SciPy, NumPy, BLAS, CPU): the design
  numbers inside the graphs come from SciPy's ``expm`` and Lyapunov solver;

so a hit returns what a fresh build in this process would return, bit for bit, and an entry cannot
go stale: any other input is another key.  Where that identity is unknown (the linalg memo is off)
or there is no cache folder, the memo is off and every call builds.

Entries live in ``<cache_dir>/objects/``: a header line with the format, the payload's SHA-256 and
the full key the entry answers (JSON: the kind, every part, the fingerprint, the versions and the
library identity: what the file name hashes), then the pickle.  The folder and the file are checked
first (:mod:`hsv_casadi.core.cache_folder`: the user's own, writable by nobody else), then the key
is compared with the request's, then the checksum, and only then is the payload unpickled; an entry
that answers another key (moved or copied from another file) or is damaged is rebuilt with a
one-line note on stderr (an older version's entry silently), and rewritten; writes go aside and are
renamed into place.

Two holes a plain ``repr`` key or a lazily read fingerprint would leave, closed here:

* ``repr`` is not exact for NumPy scalars (NumPy 1.x, or ``np.set_printoptions(legacy=...)``,
  prints ``np.float32(0.002)`` as ``0.002``), ignores ``field(repr=False)`` and names a class
  without its module; :func:`exact_text` encodes every field, every float as ``float.hex`` with its
  type, and refuses (memo off) classes defined outside the packages that build the object (a
  user's subclass may override what the build calls, in code no fingerprint covers);
* a long-running process (a notebook, ``importlib.reload``) may run other code than its files hold
  once they are edited: the fingerprint is read when the builders are imported
  (:func:`prime_fingerprint`) and an entry is stored only if the files still hash to it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
import sys
from pathlib import Path
from typing import Callable, Optional, Sequence, TypeVar

import casadi as ca
import numpy as np

from .codegen import package_fingerprint, source_fingerprint
from . import cache_folder, linalg_memo

_FORMAT = b"hsv-build-memo 2"
T = TypeVar("T")


def memoized_build(kind: str, parts: Sequence[str], roots: Sequence[Path], build: Callable[[], T]) -> T:
    """``build()``, or the object an earlier process built from the same inputs and code.

    Parameters
    ----------
    kind : str
        What is built (a file-name prefix), e.g. ``"controller-l1"``.
    parts : sequence of str
        Everything else ``build`` depends on, as exact text (:func:`exact_text`).
    roots : sequence of path
        Package folders whose code ``build`` runs (hashed with :func:`~hsv_casadi.core.codegen.package_fingerprint`).
    build : callable() -> object
        Builds the object (called on a miss; its result must pickle to be stored).
    """
    entry = _entry(kind, parts, roots)
    if entry is None:
        return build()
    path, key = entry
    hit = _read(path, key)
    if hit is not _MISS:
        return hit
    value = build()
    if source_fingerprint(roots) == package_fingerprint(roots):  # else this process may run other code than its files
        _write(path, value, key)
    return value


def prime_fingerprint(roots: Sequence[Path]) -> None:
    """Read the fingerprint of ``roots`` now, as the code that builds is imported (see the module docstring)."""
    package_fingerprint(roots)


def exact_text(value, roots: Sequence[Path]) -> Optional[str]:
    """Text that determines ``value`` exactly, or None if it has none (then the memo is off for the call).

    ``None``, ``bool``, ``int``, ``str``, ``float`` (``float.hex``), NumPy's real scalars (type and
    value), tuples of those and dataclasses of the packages ``roots`` (every field, whatever its
    ``repr``; no attribute beyond the fields).

    Parameters
    ----------
    value : object
        A builder's input.
    roots : sequence of path
        Package folders whose dataclasses are accepted (the packages that build the object).
    """
    return _exact(value, {Path(r).name for r in roots})


def _exact(v, packages: set) -> Optional[str]:
    t = type(v)
    if v is None or t in (bool, int, str):
        return f"{t.__name__}:{v!r}"
    if t is float:
        return f"float:{v.hex()}"
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        if isinstance(v, np.floating) and v.dtype.itemsize > 8:
            return None  # long double: float() would round it
        text = float(v).hex() if isinstance(v, np.floating) else repr(int(v))
        return f"numpy.{v.dtype.name}:{text}"
    if t is tuple:
        items = [_exact(x, packages) for x in v]
        return None if None in items else "(" + ",".join(items) + ")"
    if dataclasses.is_dataclass(v) and not isinstance(v, type) and t.__module__.split(".")[0] in packages:
        names = [f.name for f in dataclasses.fields(v)]
        if set(getattr(v, "__dict__", {})) - set(names):
            return None  # attributes set beside the fields: not described by them
        items = [_exact(getattr(v, n), packages) for n in names]
        return None if None in items else (f"{t.__module__}.{t.__qualname__}("
                                           + ",".join(f"{n}={x}" for n, x in zip(names, items)) + ")")
    return None


def entry_path(kind: str, parts: Sequence[str], roots: Sequence[Path]) -> Optional[Path]:
    """The file holding the object for these inputs, or None when the memo is off."""
    entry = _entry(kind, parts, roots)
    return None if entry is None else entry[0]


def _entry(kind: str, parts: Sequence[str], roots: Sequence[Path]) -> Optional[tuple]:
    """(file, full key as one line of JSON) of the object for these inputs, or None when the memo is off."""
    folder = linalg_memo.memo_folder("objects")  # None: no library identity or no cache folder
    if folder is None:
        return None
    key = [kind, *parts, package_fingerprint(roots), ca.__version__, linalg_memo.library_identity(),
           sys.implementation.cache_tag or "", str(pickle.HIGHEST_PROTOCOL)]
    h = hashlib.sha256()
    for part in key:
        h.update(part.encode())
        h.update(b"\0")
    return folder / f"{kind}-{h.hexdigest()[:32]}.pickle", json.dumps(key).encode()


_MISS = object()


def _read(path: Path, key: bytes):
    """The object stored in ``path`` for ``key``, or ``_MISS``: the key is compared before anything is unpickled."""
    data = cache_folder.read_entry(path)  # no link; the user's own file in the user's own folder
    if data is None:
        return _MISS
    head, _, payload = data.partition(b"\n")
    if not head.startswith(_FORMAT + b" "):
        return _MISS  # another format (an older version's entry): rebuilt and rewritten
    digest, _, stored = head[len(_FORMAT) + 1:].partition(b" ")
    if stored != key:
        print(f"hsv: cached object {path} answers another key; rebuilding it", file=sys.stderr)
        return _MISS
    if digest != hashlib.sha256(payload).hexdigest().encode():
        print(f"hsv: cached object {path} does not match its checksum (truncated or corrupted); rebuilding it",
              file=sys.stderr)
        return _MISS
    try:
        return pickle.loads(payload)
    except Exception:  # noqa: BLE001 - any failure to unpickle is a miss, and the entry is rewritten
        return _MISS


def _write(path: Path, value, key: bytes) -> None:
    try:
        payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 - an object that does not pickle is simply not memoized
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        cache_folder.entry_folder(path.parent.parent, path.parent.name, create=True)
        tmp.write_bytes(_FORMAT + b" " + hashlib.sha256(payload).hexdigest().encode() + b" " + key + b"\n" + payload)
        os.replace(tmp, path)
    except OSError:  # an unwritable or full cache only costs the next process the build
        try:
            tmp.unlink()  # no partial file left behind
        except OSError:
            pass
