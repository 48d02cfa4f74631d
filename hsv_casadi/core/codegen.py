"""C code generation of CasADi Functions, compiled once and cached by content hash.

``compiled(fn)`` writes ``fn`` as C with CasADi's code generator, compiles it with the system
C compiler at ``-O3`` into a shared object, loads it with ``casadi.external`` and returns the
loaded Function, a drop-in replacement for ``fn``.

The cache lives in one folder per Function, ``<cache_dir>/<name>-<hash>/``, where the hash
covers the generated C source, the compiler (name and ``--version``), the flags, the machine
architecture and OS, and the CasADi version.  A changed
Function therefore gets a new file name: loading a rebuilt ``.so`` from the *same* path in
one process would silently return the old code (casadi issue 1361).  Compilation happens only
when that folder has no ``.so`` yet, and says what it compiles on stderr.  Each library has a
checksum file (``<key>.so.sha256``) and a provenance record (``<key>.so.key``: the library's SHA-256
and the full text of the key it answers, the C source among it) written at compile time; a cached
library whose bytes no longer match them (truncated or corrupted: loading such a file can crash
the process with SIGBUS), whose record names another key (a library moved or copied from another
folder, a foreign file) or that fails to load is rebuilt once, automatically, with a one-line note
on stderr; nothing is loaded before these checks.  Code
generation is not thread-safe (casadi issues 2463, 3518): use processes, not threads, for
parallel work.

The cache folder is ``$HSV_CACHE_DIR``, else ``$XDG_CACHE_HOME/hsv-casadi``, else
``~/.cache/hsv-casadi``: per user, never the working folder, so every command runs from a
read-only folder and one configuration compiles once per machine.  It is opened by
:mod:`hsv_casadi.core.cache_folder` (created 0700; refused unless it is the user's own).

:func:`generate_c` is the one CasADi code-generator routine: the compiled backend here and
``hsv export-c`` (:mod:`hsv_casadi.export`) both call it.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import casadi as ca

from . import cache_folder
from .cache_folder import CACHE_ENV
from .errors import HsvError


class CompilationError(HsvError, RuntimeError):
    """The C compiler failed or is missing."""


def default_cache_dir() -> Path:
    """``$HSV_CACHE_DIR``, else ``$XDG_CACHE_HOME/hsv-casadi``, else ``~/.cache/hsv-casadi``.

    A relative ``XDG_CACHE_HOME`` is ignored, as the XDG base-directory specification asks.
    """
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "hsv-casadi"
    try:
        return Path.home() / ".cache" / "hsv-casadi"
    except RuntimeError:  # no home folder (e.g. a service account without HOME or passwd entry)
        raise CompilationError(f"no cache folder: HOME is not set; set {CACHE_ENV} to a writable folder") from None


@dataclass(frozen=True)
class CodegenOptions:
    """How generated C is compiled (in the spirit of acados' code-generation options)."""

    compiler: str = field(default_factory=lambda: os.environ.get("CC", "gcc"))
    # -ffp-contract=off: no fused multiply-add, whatever the target (the C must round like the VM and NumPy).
    flags: tuple = ("-O3", "-ffp-contract=off", "-fno-semantic-interposition", "-fPIC", "-shared")
    cache_dir: Optional[str] = None  # None: default_cache_dir() at call time
    verbose: bool = True  # say on stderr what is compiled

    def command(self, source: Path, target: Path) -> list[str]:
        return [self.compiler, *self.flags, str(source), "-o", str(target), "-lm"]


_LOADED: dict[str, Any] = {}  # loaded libraries by content key, per process


@dataclass(frozen=True)
class GeneratedC:
    """C text CasADi generated for one or more Functions: the source and, if asked, its header."""

    source: str
    header: Optional[str] = None


def generate_c(name: str, functions: Sequence[ca.Function], with_header: bool = False) -> GeneratedC:
    """C that CasADi's code generator writes for ``functions``, as one file ``<name>.c`` (and ``<name>.h``).

    CasADi's generator only writes to disk, so it runs in a private temporary folder that is
    removed afterwards.

    Parameters
    ----------
    name : str
        Base name of the generated files.
    functions : sequence of casadi.Function
        Functions to generate into the one file; their names are the C entry points.
    with_header : bool
        Also return the header declaring the entry points (the source is the same either way).
    """
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": with_header})
        for fn in functions:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        folder = Path(tmp)
        return GeneratedC((folder / f"{name}.c").read_text(),
                          (folder / f"{name}.h").read_text() if with_header else None)


def generate_source(fn: ca.Function) -> str:
    """The C source CasADi generates for ``fn`` (one self-contained file, no header).

    Parameters
    ----------
    fn : casadi.Function
        Function to generate.
    """
    return generate_c(fn.name(), [fn]).source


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
    return _compiled(fn, options)[0]


def _compiled(fn: ca.Function, options: CodegenOptions) -> tuple[ca.Function, str]:
    """(loaded Function, cache key ``<name>-<content hash>``) of ``fn``."""
    name = fn.name()
    return _compiled_source(name, generate_source(fn), lambda lib: ca.external(name, str(lib)), options)


#: What a loader raises for a library that does not load: casadi.external RuntimeError, ctypes OSError.
_LOAD_ERRORS = (RuntimeError, OSError)


def _cache_root(options: CodegenOptions) -> Path:
    """The opened cache folder (:func:`hsv_casadi.core.cache_folder.open_root`); CompilationError if it cannot be made."""
    where = options.cache_dir or default_cache_dir()
    try:
        return cache_folder.open_root(where)
    except OSError as err:
        raise CompilationError(f"cannot create the code cache folder {where}: {err.strerror or err}; "
                               f"set {CACHE_ENV} to a writable folder") from None


def check_cache_folder(options: CodegenOptions = CodegenOptions()) -> Path:
    """The cache folder, opened and checked now (its owner and mode, that it can be made and written): a
    command calls this before it starts, so an unusable cache is its one error line, not a failure midway."""
    root = _cache_root(options)
    try:
        with tempfile.TemporaryFile(dir=root):  # the probe of core/validation._check_writable_folder
            pass
    except OSError as err:
        raise CompilationError(f"cannot write the code cache folder {root}: {err.strerror or err}; "
                               f"set {CACHE_ENV} to a writable folder") from None
    return root


def _content_key_text(name: str, source: str, options: CodegenOptions) -> str:
    """The full key a content-keyed library answers (what :func:`source_hash` hashes, and the name), as one line."""
    return json.dumps([name, source, options.compiler, _compiler_identity(options.compiler), " ".join(options.flags),
                       platform.machine(), platform.system(), ca.__version__])


def _compiled_source(name: str, source: str, load: Callable[[Path], Any], options: CodegenOptions) -> tuple[Any, str]:
    """(``load(library)``, cache key ``<name>-<content hash>``) of the C ``source``, compiled once per content hash."""
    digest = source_hash(source, options)
    key = f"{name}-{digest}"
    if key in _LOADED:
        return _LOADED[key], key
    root = _cache_root(options)
    folder = root / key
    lib = folder / f"{key}.so"
    key_text = _content_key_text(name, source, options)
    built = False
    present = cache_folder.entry_folder(root, key) is not None and os.path.lexists(lib)
    if not present:
        _build(name, source, digest, root, key, key_text, options)
        built = True
    else:
        # dlopen of a truncated file can die with SIGBUS instead of failing, and a library runs its
        # constructors when loaded: check its bytes and the key it answers before loading it.
        problem = _library_problem(lib)
        if problem:
            print(f"hsv: cached library {lib} {problem}; rebuilding it", file=sys.stderr)
        else:
            problem = _provenance_problem(lib, key_text)
            if problem:
                print(f"hsv: cached library {lib} failed to load ({problem}); rebuilding it", file=sys.stderr)
        if problem:
            _build(name, source, digest, root, key, key_text, options, announce=False)
            built = True
    try:
        loaded = load(lib)
    except _LOAD_ERRORS as err:
        if built:  # a library compiled just now that does not load: rebuilding would not help
            raise CompilationError(f"library {lib} does not load: {_last_line(err)}") from None
        # Intact bytes of our key that still fail to load (a changed system library): rebuild once.
        # Safe at the same path: the failed load left no handle to reuse (casadi#1361).
        print(f"hsv: cached library {lib} failed to load ({_last_line(err)}); rebuilding it", file=sys.stderr)
        _build(name, source, digest, root, key, key_text, options, announce=False)
        try:
            loaded = load(lib)
        except _LOAD_ERRORS as err2:
            raise CompilationError(f"library {lib} rebuilt but still fails to load: {_last_line(err2)}") from None
    _LOADED[key] = loaded
    return loaded, key


def source_fingerprint(roots: Sequence[Path]) -> str:
    """Hash of every ``*.py`` file under ``roots`` (relative paths and bytes): the code that builds a Function.

    Read afresh on every call; :func:`package_fingerprint` is the same value, read once per process.

    Parameters
    ----------
    roots : sequence of path
        Package folders.
    """
    return _combine(roots, _tree_digest)


def package_fingerprint(roots: Sequence[Path]) -> str:
    """:func:`source_fingerprint` with each folder read once per process (the installed packages' own code).

    Parameters
    ----------
    roots : sequence of path
        Package folders.
    """
    return _combine(roots, lambda root: _cached_tree_digest(os.path.realpath(root)))


def _combine(roots: Sequence[Path], digest: Callable[[str], str]) -> str:
    h = hashlib.sha256()
    for root in roots:
        h.update(f"{Path(root).name}\0{digest(str(root))}\0".encode())
    return h.hexdigest()


def _tree_digest(root: str) -> str:
    h = hashlib.sha256()
    for folder, subfolders, files in os.walk(root):
        subfolders.sort()  # a fixed order, whatever the file system's
        rel = os.path.relpath(folder, root).replace(os.sep, "/")
        for name in sorted(f for f in files if f.endswith(".py")):
            with open(os.path.join(folder, name), "rb") as fh:
                h.update(f"{rel}/{name}\0".encode())
                h.update(fh.read())
    return h.hexdigest()


_cached_tree_digest = lru_cache(maxsize=None)(_tree_digest)


def _input_key_parts(name: str, parts: Sequence[str], options: CodegenOptions) -> list:
    """Everything :func:`input_key` hashes, as text: the full key an index entry answers."""
    return [str(part) for part in (name, *parts, options.compiler, _compiler_identity(options.compiler),
                                   " ".join(options.flags), platform.machine(), platform.system(), ca.__version__)]


def input_key(name: str, parts: Sequence[str], options: CodegenOptions) -> str:
    """Cheap cache key: a hash of what determines the generated code, computed without building it.

    Covers ``parts`` (the caller's inputs: source fingerprint, parameters, settings...), the
    compiler (name and ``--version``), the flags, the machine and OS, and the CasADi version.

    Parameters
    ----------
    name : str
        Function name.
    parts : sequence of str
        Everything the caller's Function depends on.
    options : CodegenOptions
        Compiler and flags.
    """
    h = hashlib.sha256()
    for part in _input_key_parts(name, parts, options):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def compiled_by_key(name: str, parts: Sequence[str], build: Callable[[], ca.Function],
                    options: CodegenOptions = CodegenOptions()) -> ca.Function:
    """The compiled Function ``build()`` would give, loaded without calling ``build`` when its inputs are known.

    ``<cache_dir>/keys/<name>-<input key>`` (see :func:`input_key`) names the content-keyed
    library :func:`compiled` made from the same inputs, with the library's SHA-256 and the full
    text of the inputs it answers; a warm run whose inputs equal that text loads the library
    directly (if its bytes are those recorded), skipping the symbolic graph and the code
    generation.  A changed input gives another key, so it builds, generates and compiles (or finds
    the content-keyed library) as :func:`compiled` does; an index entry that records other inputs
    (moved or copied from another file) is rewritten, with a note.

    Parameters
    ----------
    name : str
        Name of the Function ``build`` returns.
    parts : sequence of str
        Everything that determines it (see :func:`input_key`).
    build : callable() -> casadi.Function
        Builds the symbolic Function (called only on a miss).
    options : CodegenOptions
        Compiler, flags and cache folder.
    """
    return library_by_key(name, parts, lambda: generate_source(build()), lambda lib: ca.external(name, str(lib)),
                          options)


def library_by_key(name: str, parts: Sequence[str], build_source: Callable[[], str], load: Callable[[Path], Any],
                   options: CodegenOptions = CodegenOptions()) -> Any:
    """``load(library)`` of the C that ``build_source()`` returns, compiled once; a warm run skips ``build_source``.

    The general form of :func:`compiled_by_key` for C that is not one CasADi Function (e.g. generated
    Functions with a hand-written driver, loaded with :mod:`ctypes`): the same input-key index, the
    same content-keyed library folder, checksum and rebuild-once rules.

    Parameters
    ----------
    name : str
        Base name of the library (and of its C file).
    parts : sequence of str
        Everything that determines the source (see :func:`input_key`).
    build_source : callable() -> str
        Writes the C source (called only on a miss).
    load : callable(path) -> object
        Loads a library file (``RuntimeError`` or ``OSError`` if it does not load).
    options : CodegenOptions
        Compiler, flags and cache folder.
    """
    root = _cache_root(options)
    wanted = _input_key_parts(name, parts, options)
    index_name = f"{name}-{input_key(name, parts, options)}"
    keys = cache_folder.entry_folder(root, "keys")
    record = cache_folder.read_entry(keys / index_name) if keys is not None else None
    if record is not None and not record.startswith(_INDEX_FORMAT.split()[0].encode()):
        record = None  # an older version's index (the bare content key): a plain miss, rewritten below
    if record is not None:
        entry = _parse_index(record)
        if entry is None or entry[0] != wanted or not entry[1].startswith(f"{name}-") or "/" in entry[1]:
            print(f"hsv: cache index {keys / index_name} is damaged or records another key; rebuilding it",
                  file=sys.stderr)
        else:
            _, key, stamp = entry
            if key in _LOADED:
                return _LOADED[key]
            lib = root / key / f"{key}.so"
            data = cache_folder.read_entry(lib) if cache_folder.entry_folder(root, key) is not None else None
            if data is not None and _stamp(data) == stamp:  # the very bytes compiled for this key
                try:
                    _LOADED[key] = load(lib)
                    return _LOADED[key]
                except _LOAD_ERRORS:
                    pass  # fall through: rebuild through the content-keyed path
    loaded, key = _compiled_source(name, build_source(), load, options)
    try:
        data = cache_folder.read_entry(root / key / f"{key}.so")
        keys = cache_folder.entry_folder(root, "keys", create=True)
        if data is not None and keys is not None:
            index = keys / index_name
            tmp = index.with_name(f".{index.name}.{os.getpid()}.tmp")
            tmp.write_text(f"{_INDEX_FORMAT} {key} {_stamp(data).strip()} {json.dumps(wanted)}\n")
            os.replace(tmp, index)
    except OSError:
        pass  # an unwritable index only costs the next run the code generation
    return loaded


#: First words of an index entry ``keys/<name>-<input key>``: the format, then the content key, the
#: library's SHA-256 and size, then the full input key (JSON) it answers.
_INDEX_FORMAT = "hsv-library-index 1"


def _parse_index(record: bytes) -> Optional[tuple]:
    """(input key parts, content key, library stamp) of an index entry, or None if it is not one."""
    try:
        text = record.decode()
        fmt1, fmt2, key, sha, size, parts = text.split(" ", 5)
        if f"{fmt1} {fmt2}" != _INDEX_FORMAT or not text.endswith("\n"):
            return None
        wanted = json.loads(parts)
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(wanted, list):
        return None
    return wanted, key, f"{sha} {size}\n"


def _last_line(err: Exception) -> str:
    text = str(err).strip()
    return text.splitlines()[-1][:300] if text else type(err).__name__


def _stamp_path(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _stamp(data: bytes) -> str:
    return f"{hashlib.sha256(data).hexdigest()} {len(data)}\n"


def _key_path(lib: Path) -> Path:
    return lib.with_name(lib.name + ".key")


#: First words of a library's provenance record ``<key>.so.key``: the format, the library's SHA-256 and
#: size, then the full key it answers (JSON: name, C source, compiler, flags, machine, CasADi).
_RECORD_FORMAT = "hsv-library 1"


def _library_problem(lib: Path) -> Optional[str]:
    """Why the cached ``lib`` must not be loaded (its bytes differ from what was compiled), or None."""
    expected = cache_folder.read_entry(_stamp_path(lib))
    if expected is None:
        return "has no checksum (written by an older version or an interrupted build)"
    actual = cache_folder.read_entry(lib)
    if actual is None:
        return "cannot be read (not a regular file)"
    return None if _stamp(actual).encode() == expected else "does not match its checksum (truncated or corrupted)"


def _provenance_problem(lib: Path, key_text: str) -> Optional[str]:
    """Why the cached ``lib`` does not answer the key ``key_text`` (its record says otherwise), or None."""
    record = cache_folder.read_entry(_key_path(lib))
    data = cache_folder.read_entry(lib)
    if record is None:
        return "no record of the key it answers"
    if data is None or record != f"{_RECORD_FORMAT} {_stamp(data).strip()} {key_text}\n".encode():
        return "not the library compiled for this key"
    return None


def run_compiler(command: Sequence[str], what: str, cwd: Optional[Path] = None) -> None:
    """Run a C compiler command line (``command[0]`` the compiler); :class:`CompilationError` if it is missing or fails.

    Parameters
    ----------
    command : sequence of str
        The compiler and its arguments.
    what : str
        What is compiled, for the error message.
    cwd : path, optional
        Working folder of the compiler.
    """
    if shutil.which(command[0]) is None:
        raise CompilationError(f"C compiler {command[0]!r} not found; install gcc or set CC")
    try:
        res = subprocess.run(list(command), cwd=cwd, capture_output=True, text=True)
    except OSError as err:  # found but not runnable (a bad binary, no permission)
        raise CompilationError(f"cannot run the C compiler {command[0]!r}: {err.strerror or err}") from None
    if res.returncode != 0:
        raise CompilationError(f"compiling {what} failed:\n{res.stderr.strip()[:2000]}")


def _build(name: str, source: str, digest: str, root: Path, key: str, key_text: str, options: CodegenOptions,
           announce: bool = True) -> None:
    """Compile ``source`` into ``root/key/key.so`` (aside, then renamed into place: safe for concurrent processes)."""
    try:
        folder = cache_folder.entry_folder(root, key, create=True)
    except OSError as err:
        raise CompilationError(f"cannot create the code cache folder {root / key}: {err.strerror or err}; "
                               f"set {CACHE_ENV} to a writable folder") from None
    lib = folder / f"{key}.so"
    if shutil.which(options.compiler) is None:  # before announcing a compilation that cannot run
        raise CompilationError(f"C compiler {options.compiler!r} not found; install gcc or set CC")
    # A private work folder per process (another one may be compiling too), the same file names in each:
    # the library's bytes do not depend on the process that compiled it (the source name is in the ELF).
    work = folder / f".build-{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    try:
        _build_in(work, folder, lib, name, source, digest, key_text, options, announce)
    except OSError as err:  # the cache's disk (full, read-only): an environment error naming that folder
        raise CompilationError(f"cannot write the code cache folder {root}: {err.strerror or err}; free space there "
                               f"or set {CACHE_ENV} to another folder") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _build_in(work: Path, folder: Path, lib: Path, name: str, source: str, digest: str, key_text: str,
              options: CodegenOptions, announce: bool) -> None:
    os.mkdir(work, 0o700)
    src = work / f"{name}.c"
    src.write_text(source)
    if options.verbose and announce:
        print(f"hsv: compiling {name} ({len(source) // 1024} kB of C, hash {digest}) "
              f"with {options.compiler} {' '.join(options.flags)}", file=sys.stderr)
    tmp = work / lib.name
    run_compiler(options.command(Path(src.name), Path(tmp.name)), str(folder / src.name), cwd=work)
    # Checksum and record first, then the library: a reader never sees a library without its sidecars.
    stamp = _stamp(tmp.read_bytes())
    for sidecar, text in ((_stamp_path(lib), stamp),
                          (_key_path(lib), f"{_RECORD_FORMAT} {stamp.strip()} {key_text}\n")):
        aside = work / sidecar.name
        aside.write_text(text)
        os.replace(aside, sidecar)
    os.replace(tmp, lib)
    os.replace(src, folder / f"{name}.c")
