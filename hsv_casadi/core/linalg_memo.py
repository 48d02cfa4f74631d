"""SciPy's ``expm`` and ``solve_continuous_lyapunov``, memoized on disk: ``hsv simulate`` without importing SciPy.

Importing ``scipy.linalg`` costs 0.15-0.2 s, about a fifth of a whole ``hsv simulate``, for a dozen
small design computations (the exact ZOH of the loops and command filters, the loops' Lyapunov
matrices, the uncertainty process) whose inputs are the same on every run of the same settings.
Each result is stored under a key hashing the function, the exact bytes of its inputs and the
identity of everything that computes it, so an entry holds the very bits a fresh SciPy call on
this machine returns, and no entry can go stale: another input, SciPy, NumPy, BLAS or CPU is
another key (a miss computes with SciPy and stores the result).

The identity is: the wheel RECORDs of the installed ``scipy`` and ``numpy`` (a hash of every file
they installed, their vendored OpenBLAS among them), the CPU model and feature flags from
``/proc/cpuinfo`` and NumPy (OpenBLAS and NumPy pick their kernels by them), glibc, and every
``OPENBLAS_*``, ``GOTO*``, ``OMP_*``, ``MKL_*``, ``NPY_*`` and ``SCIPY_*`` environment variable.  Without a RECORD that vendors the BLAS (a conda or
system SciPy, whose BLAS can be swapped underneath), without ``/proc/cpuinfo`` or without a cache
folder, the memo is off and every call is SciPy's.

Entries live in ``<cache_dir>/linalg/`` (:func:`hsv_casadi.core.codegen.default_cache_dir`, opened by
:mod:`hsv_casadi.core.cache_folder`), one file each: a header line with the result's dtype, order,
shape, SHA-256 and the length of its key, then the full key (the function's name, the library
identity and the exact shape and bytes of every input: what the file name hashes), then the result's
raw bytes.  An entry is used only if its key equals the request's, byte for byte; one that answers
another key (moved or copied from another file) or is damaged is recomputed with a one-line note on
stderr, and rewritten; writes go aside and are renamed into place.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import platform
import sys
from functools import lru_cache
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from . import cache_folder
from .codegen import default_cache_dir
from .errors import HsvError

_FORMAT = b"hsv-linalg-memo 2"
_ENV_PREFIXES = ("OPENBLAS_", "GOTO", "OMP_", "MKL_", "NPY_", "SCIPY_")


def expm(a: np.ndarray) -> np.ndarray:
    """``scipy.linalg.expm(a)``, bit for bit (memoized for a float64 ``a``)."""
    def compute():
        import scipy.linalg  # noqa: PLC0415 - only on a miss (start-up time of hsv simulate)
        return scipy.linalg.expm(a)
    return _memoized("expm", (a,), compute)


def solve_continuous_lyapunov(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``scipy.linalg.solve_continuous_lyapunov(a, q)`` (``a X + X a^H = q``), bit for bit (memoized for float64)."""
    def compute():
        import scipy.linalg  # noqa: PLC0415 - only on a miss (start-up time of hsv simulate)
        return scipy.linalg.solve_continuous_lyapunov(a, q)
    return _memoized("solve_continuous_lyapunov", (a, q), compute)


def _memoized(name: str, inputs: tuple, compute: Callable[[], np.ndarray]) -> np.ndarray:
    entry = _entry(name, inputs)
    if entry is None:
        return compute()
    path, key = entry
    hit = _read(path, key)
    if hit is not None:
        return hit
    result = compute()  # the caller's own arguments, exactly as an unmemoized call would pass them
    # A strided result would come back contiguous, and NumPy may then take another matmul path.
    if isinstance(result, np.ndarray) and result.dtype == np.float64 and (result.flags.c_contiguous
                                                                            or result.flags.f_contiguous):
        _write(path, result, key)
    return result


def entry_path(name: str, inputs: tuple) -> Optional[Path]:
    """The file holding ``name(*inputs)``, or None when the memo is off for this call."""
    entry = _entry(name, inputs)
    return None if entry is None else entry[0]


def _entry(name: str, inputs: tuple) -> Optional[tuple]:
    """(file, full key) of ``name(*inputs)``, or None when the memo is off for this call."""
    if not all(isinstance(x, np.ndarray) and x.dtype == np.float64 for x in inputs):
        return None  # only real double arrays are keyed (all the project passes)
    folder = memo_folder("linalg")
    if folder is None:
        return None
    key = bytearray(f"{name}\0{library_identity()}\0".encode())
    for x in inputs:
        key += f"{x.shape}\0".encode()
        key += np.ascontiguousarray(x).tobytes()
    return folder / f"{name}-{hashlib.sha256(key).hexdigest()[:32]}", bytes(key)


def memo_folder(name: str) -> Optional[Path]:
    """``<cache_dir>/<name>`` for an on-disk memo, or None when memos are off here.

    Off without a :func:`library_identity` (then no result can be keyed to what computed it) or
    without a cache folder (no HOME); every call then computes.  Shared by this memo and
    :mod:`hsv_casadi.core.build_memo`.  The cache folder and an existing sub-folder are checked
    (:mod:`hsv_casadi.core.cache_folder`) before it is returned; one that is not the user's own raises
    :class:`~hsv_casadi.core.errors.UntrustedCacheError`.

    Parameters
    ----------
    name : str
        The memo's sub-folder.
    """
    if library_identity() is None:
        return None
    try:
        where = default_cache_dir()
    except HsvError:  # no HOME
        return None
    try:
        root = cache_folder.open_root(where)
        cache_folder.entry_folder(root, name)
    except OSError:  # cannot be created (a file in the way, no permission): memo off
        return None
    return root / name


@lru_cache(maxsize=1)
def library_identity() -> Optional[str]:
    """Hash of what determines SciPy's results here (see the module docstring), or None (memo off)."""
    h = hashlib.sha256()
    for dist in ("scipy", "numpy"):
        record = _wheel_record(dist)
        if record is None:
            return None
        h.update(record)
    try:
        blocks = Path("/proc/cpuinfo").read_text().split("\n\n")
    except OSError:
        return None
    # The first CPU's whole entry (x86: vendor, family, model, flags; ARM: implementer, part, features)
    # but for the fields that change while it runs (clock) or between boots (BogoMIPS).
    cpu = [line for line in blocks[0].splitlines()
           if line.split(":")[0].strip().lower() not in ("cpu mhz", "bogomips")]
    try:
        from numpy._core._multiarray_umath import __cpu_features__  # noqa: PLC0415 - NumPy >= 2
    except ImportError:
        from numpy.core._multiarray_umath import __cpu_features__  # noqa: PLC0415 - NumPy 1.x
    env = sorted((k, v) for k, v in os.environ.items() if k.startswith(_ENV_PREFIXES))
    libc = os.confstr("CS_GNU_LIBC_VERSION") if "CS_GNU_LIBC_VERSION" in os.confstr_names else ""
    for part in (*cpu, repr(sorted(__cpu_features__.items())), repr(env), libc, platform.machine(),
                 sys.implementation.cache_tag or ""):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _wheel_record(dist: str) -> Optional[bytes]:
    """The RECORD of the one wheel that installed the importable ``dist``, if it vendors its libraries."""
    spec = importlib.util.find_spec(dist)  # locates the package without importing it
    if spec is None or not spec.submodule_search_locations:
        return None
    site = Path(next(iter(spec.submodule_search_locations))).parent
    records = list(site.glob(f"{dist}-*.dist-info/RECORD"))
    if len(records) != 1:
        return None  # none, or several installs: which files run is unclear
    try:
        data = records[0].read_bytes()
    except OSError:
        return None
    return data if f"\n{dist}.libs/".encode() in data else None


def _read(path: Path, key: Optional[bytes] = None) -> Optional[np.ndarray]:
    """The result stored in ``path`` if it answers ``key`` (any key if None), else None (with a note if it is an
    entry of this format that answers another key or is damaged)."""
    data = cache_folder.read_entry(path)
    if data is None:
        return None
    head, _, rest = data.partition(b"\n")
    fields = head.split(b" ")
    if len(fields) != 7 or b" ".join(fields[:2]) != _FORMAT:
        return None  # another format (an older version's entry): a plain miss, rewritten
    dtype, order, shape, digest, key_len = (f.decode("ascii", "replace") for f in fields[2:])
    try:
        dims = tuple(int(d) for d in shape.split(",") if d)
        n_key = int(key_len)
    except ValueError:
        dims, n_key = None, -1
    stored, payload = rest[:n_key], rest[n_key:]
    problem = None
    if dims is None or n_key < 0 or dtype != np.dtype(np.float64).str or order not in ("C", "F") \
            or hashlib.sha256(payload).hexdigest() != digest or 8 * int(np.prod(dims)) != len(payload):
        problem = "is damaged"
    elif key is not None and stored != key:
        problem = "answers another key"
    if problem:
        print(f"hsv: cached result {path} {problem}; recomputing it", file=sys.stderr)
        return None
    return np.frombuffer(payload, dtype=np.float64).reshape(dims, order=order).copy(order=order)


def _write(path: Path, result: np.ndarray, key: bytes = b"") -> None:
    order = "F" if np.isfortran(result) else "C"  # the layout SciPy returned, restored on a hit
    payload = result.tobytes(order=order)
    head = f"{_FORMAT.decode()} {result.dtype.str} {order} {','.join(map(str, result.shape))} " \
           f"{hashlib.sha256(payload).hexdigest()} {len(key)}\n"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        cache_folder.entry_folder(path.parent.parent, path.parent.name, create=True)
        tmp.write_bytes(head.encode() + key + payload)
        os.replace(tmp, path)
    except OSError:
        pass  # an unwritable cache only costs the next run the SciPy import
