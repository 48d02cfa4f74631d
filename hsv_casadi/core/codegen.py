"""C code generation of CasADi Functions, compiled once and cached by content hash.

``compiled(fn)`` writes ``fn`` as C with CasADi's code generator, compiles it with the system
C compiler at ``-O3`` into a shared object, loads it with ``casadi.external`` and returns the
loaded Function, a drop-in replacement for ``fn``.

The cache lives in one folder per Function, ``<cache_dir>/<name>-<hash>/``, where the hash
covers the generated C source, the compiler (name and ``--version``), the flags, the machine
architecture and OS, and the CasADi version.  A changed
Function therefore gets a new file name: loading a rebuilt ``.so`` from the *same* path in
one process would silently return the old code (casadi issue 1361).  Compilation happens only
when that folder has no ``.so`` yet, and says what it compiles on stderr.  Code generation is
not thread-safe (casadi issues 2463, 3518): use processes, not threads, for parallel work.
"""
from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Optional

import casadi as ca

from .errors import HsvError

#: Environment variable that overrides the cache folder.
CACHE_ENV = "HSV_CACHE_DIR"


class CompilationError(HsvError, RuntimeError):
    """The C compiler failed or is missing."""


def default_cache_dir() -> Path:
    """``$HSV_CACHE_DIR``, else ``.hsv_cache`` in the current folder (git-ignored in this repository)."""
    return Path(os.environ.get(CACHE_ENV) or Path.cwd() / ".hsv_cache")


@dataclass(frozen=True)
class CodegenOptions:
    """How generated C is compiled (in the spirit of acados' code-generation options)."""

    compiler: str = field(default_factory=lambda: os.environ.get("CC", "gcc"))
    flags: tuple = ("-O3", "-fPIC", "-shared")
    cache_dir: Optional[str] = None  # None: default_cache_dir() at call time
    verbose: bool = True  # say on stderr what is compiled

    def command(self, source: Path, target: Path) -> list[str]:
        return [self.compiler, *self.flags, str(source), "-o", str(target), "-lm"]


_LOADED: dict[str, ca.Function] = {}


def generate_source(fn: ca.Function) -> str:
    """The C source CasADi generates for ``fn`` (one self-contained file, no header).

    Parameters
    ----------
    fn : casadi.Function
        Function to generate.
    """
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{fn.name()}.c").read_text()


@lru_cache(maxsize=8)
def _compiler_identity(compiler: str) -> str:
    try:
        out = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30).stdout
        return out.splitlines()[0] if out else compiler
    except (OSError, subprocess.SubprocessError):
        return compiler


def source_hash(source: str, options: CodegenOptions) -> str:
    """Content hash keying the cache: C source, compiler (name and version), flags, machine and CasADi version.

    Parameters
    ----------
    source : str
        Generated C.
    options : CodegenOptions
        Compiler and flags.
    """
    h = hashlib.sha256()
    for part in (source, options.compiler, _compiler_identity(options.compiler), " ".join(options.flags),
                 platform.machine(), platform.system(), ca.__version__):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:16]


def compiled(fn: ca.Function, options: CodegenOptions = CodegenOptions()) -> ca.Function:
    """Return ``fn`` compiled to native code (generated, compiled and loaded once per content hash).

    Parameters
    ----------
    fn : casadi.Function
        The Function to compile; its name names the files.
    options : CodegenOptions
        Compiler, flags and cache folder.
    """
    source = generate_source(fn)
    digest = source_hash(source, options)
    key = f"{fn.name()}-{digest}"
    if key in _LOADED:
        return _LOADED[key]
    folder = Path(options.cache_dir or default_cache_dir()) / key
    lib = folder / f"{key}.so"
    if not lib.exists():
        folder.mkdir(parents=True, exist_ok=True)
        src = folder / f"{fn.name()}.{os.getpid()}.c"  # per process: another one may be compiling too
        src.write_text(source)
        if shutil.which(options.compiler) is None:
            raise CompilationError(f"C compiler {options.compiler!r} not found; install gcc or set CC")
        if options.verbose:
            print(f"hsv: compiling {fn.name()} ({len(source) // 1024} kB of C, hash {digest}) "
                  f"with {options.compiler} {' '.join(options.flags)}", file=sys.stderr)
        tmp = folder / f".{key}.{os.getpid()}.so"  # compile aside, then rename: safe for concurrent processes
        res = subprocess.run(options.command(src, tmp), capture_output=True, text=True)
        if res.returncode != 0:
            raise CompilationError(f"compiling {src} failed:\n{res.stderr.strip()[:2000]}")
        os.replace(tmp, lib)
        os.replace(src, folder / f"{fn.name()}.c")
    loaded = ca.external(fn.name(), str(lib))
    _LOADED[key] = loaded
    return loaded
