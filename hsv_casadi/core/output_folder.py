"""The one output writer: every file and folder a command writes, written completely or not at all,
never through a link, never over a file the tool did not write.

Folders (``hsv simulate``, ``trim-map``, ``compare-allocation``, ``export-c``, ``export-fmu``):
:func:`open_output` checks the target before any work and creates a staging folder beside it;
the caller writes every file into ``stage.path``; :meth:`StagedOutput.commit` moves the whole
output in only then.  The rules:

* Refused at once, one line naming the path (:class:`OutputTargetError`, exit 2): an empty path,
  the filesystem root, a link as the target itself (dangling, a loop, or to a folder: a link is never
  written through), a dangling link or a loop on the way to it, a file where a folder is needed, a
  location that cannot take a new folder (the staging folder is created there as the probe, so this
  holds whatever the user id: ``os.access`` lies to root).
* The staging folder (``.NAME.hsv-stage-HOST-PID-RANDOM``, private to the user while it is written)
  lives in the target's parent, so moving it in is a rename.  A missing or empty target receives it
  by one rename.
* A non-empty target must be an earlier output of this tool: it holds the manifest (:data:`MANIFEST`)
  listing every file the tool wrote with its SHA-256, the tool version and the command.  Those files
  are *owned*; anything else belongs to the user and is never overwritten or deleted.  An earlier
  output is replaced **as a whole**: the user's files are hard-linked into the stage (the very same
  files, not copies), then the stage and the old folder are exchanged in one ``renameat2`` (or, where
  the system has no exchange, the old folder is renamed aside and the new one moved in), then the old
  folder is removed.  A reader sees the old output or the new one, never a mix.  Where hard links or
  folder renames are impossible (another filesystem, a mount point) the files are moved in one by one,
  the manifest last.
* Without ``force``: refused if the target is non-empty and not an output of this tool, if an owned
  file was edited since (its hash differs, or it is no longer a regular file), or if the output holds
  another command's output.  With ``force``: a non-empty folder that is not an output is accepted, and
  edited owned files are replaced.  A file the tool did not write with the name of a file to be written
  is refused even with ``force`` (move it away).
* On failure the stage is removed and the target is untouched.  Staging folders of killed runs (their
  process is gone, or older than :data:`STALE_AFTER_S`) are removed by the next write of the same target.

Single files (``hsv linearize --out``, figures, campaign files, and every file written into a stage):
:func:`write_file` / :func:`new_file` of :mod:`hsv_casadi.core.output_file` (re-exported here) write a
temporary file beside the target created with ``O_EXCL | O_NOFOLLOW`` and rename it onto the target;
a link at the target is refused.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from .errors import OutputLocationError
from .output_file import (OutputExistsError, OutputTargetError, _about, _refuse_link, check_path_text,  # noqa: F401
                          make_folder, new_file, write_error, write_file)

#: Name of the manifest file every output folder of the tool holds.
MANIFEST = "hsv-export.json"
#: Format tag stored in the manifest, so that a foreign file with the same name is not taken for one.
MANIFEST_FORMAT = "hsv-casadi export manifest 1"
#: Tags of the writer's own folders beside a target: the stage, the old output set aside.
STAGE_TAG, ASIDE_TAG, LEGACY_TAG = ".hsv-stage-", ".hsv-old-", ".hsv-export-"
#: A staging folder whose process is alive is left alone until it is this old, s.
STALE_AFTER_S = 3600.0

#: The name the export commands have always used.
ExportTargetError = OutputTargetError



def check_output_target(target, flag: str = "--out") -> Path:
    """The resolved folder ``target``, after refusing what can never be an output folder (see module doc).

    Raises
    ------
    OutputTargetError
        An empty path, the root, a link as the target or a broken link on its way, a file in its place.
    """
    check_path_text(target, flag)
    if str(target).strip() == "":
        raise OutputTargetError(f"{flag}: an empty path is not a folder")
    given = Path(os.path.expanduser(str(target)))
    full = given if given.is_absolute() else Path.cwd() / given
    prefix = Path(full.anchor)
    for part in full.parts[1:]:
        prefix = prefix / part
        if not os.path.islink(prefix):
            continue
        try:
            os.stat(prefix)
        except OSError as err:
            kind = "a link loop" if err.errno == errno.ELOOP else f"a dangling link (to {os.readlink(prefix)})"
            where = "" if prefix == full else f" ({prefix} on its way)"
            raise OutputTargetError(f"{flag} {target}: is {kind}{where}; nothing was written") from None
        if prefix == full:
            raise OutputTargetError(f"{flag} {target}: is a symbolic link (to {os.readlink(prefix)}); hsv never "
                                    f"writes through a link: give the folder itself")
    try:
        resolved = given.resolve()
    except (RuntimeError, OSError) as err:
        raise OutputTargetError(f"{flag} {target}: cannot be resolved ({err}); a link loop?") from None
    if resolved == Path(resolved.anchor):
        raise OutputTargetError(f"{flag} {target}: refusing to write into the filesystem root")
    if os.path.lexists(resolved) and not resolved.is_dir():
        raise OutputTargetError(f"{flag} {target}: exists and is not a folder (it is a file)")
    anchor = resolved.parent
    while not os.path.lexists(anchor):
        anchor = anchor.parent
    if not anchor.is_dir():
        raise OutputTargetError(f"{flag} {target}: {anchor} is a file, not a folder")
    return resolved


# -- manifests ---------------------------------------------------------------------------------
def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a regular file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _owned_unchanged(path: Path, digest: str) -> bool:
    """``path`` is a regular file (not a link) whose bytes hash to ``digest``."""
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return False
        return sha256_file(path) == digest
    except OSError:
        return False


def read_manifest(folder: Path) -> Optional[dict]:
    """The manifest of an earlier output in ``folder``, or ``None`` if there is none or it is not one of ours."""
    path = Path(folder) / MANIFEST
    try:
        if not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        doc = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or not isinstance(doc.get("files"), dict):
        return None
    return doc


def write_owned_file(folder, name: str, data: Union[bytes, str], flag: str = "--out") -> Path:
    """Write one file into ``folder``; where ``folder`` is an earlier output (it holds the manifest) the file
    becomes one of its owned files (its SHA-256 recorded in the manifest), so a later command replacing the
    output replaces it too.  Used by commands that add a file to an output (``hsv report``).

    In an earlier output, a file of that name that the tool did not write, or an owned one edited since, is
    refused (:class:`OutputTargetError`): it belongs to the user.  Elsewhere this is :func:`write_file`.
    """
    folder = Path(folder)
    path = folder / name
    manifest = read_manifest(folder)
    if manifest is not None and os.path.lexists(path):
        digest = manifest["files"].get(name)
        if digest is None or not _owned_unchanged(path, digest):
            raise OutputTargetError(f"{flag} {path}: a file hsv did not write (or edited since) is in the way; "
                                    "move it away or choose another --out")
    write_file(path, data, flag)
    if manifest is not None:
        manifest["files"] = dict(sorted({**manifest["files"], name: sha256_file(path)}.items()))
        write_file(folder / MANIFEST, json.dumps(manifest, indent=2) + "\n", flag)
    return path


# -- staging folders ---------------------------------------------------------------------------
def _host_tag() -> str:
    return hashlib.sha256(os.uname().nodename.encode()).hexdigest()[:6]


def stage_name(target, pid: Optional[int] = None, tag: str = STAGE_TAG) -> str:
    """Name of a staging folder of ``target`` (in its parent) for process ``pid`` (default this one)."""
    return f".{Path(target).name}{tag}{_host_tag()}-{os.getpid() if pid is None else pid}-{os.urandom(4).hex()}"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _stale(entry: Path, tag: str) -> bool:
    """A writer's folder beside a target that no running writer will finish."""
    try:
        st = os.lstat(entry)
    except OSError:
        return False
    if not stat.S_ISDIR(st.st_mode):
        return False
    fields = entry.name.split(tag, 1)[1].split("-")
    if len(fields) == 3 and fields[0] == _host_tag() and fields[1].isdigit():
        pid = int(fields[1])
        if pid == os.getpid():
            return False
        if not _pid_alive(pid):
            return True
    return time.time() - st.st_mtime > STALE_AFTER_S


def clean_stale_stages(resolved: Path, parent: Optional[Path] = None) -> list[Path]:
    """Remove the staging folders of killed writes of ``resolved`` (see :func:`_stale`); return them.

    A folder set aside by a killed replacement is moved back when the target is missing (the old
    output, whole), else removed.
    """
    parent = resolved.parent if parent is None else parent
    removed = []
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for e in entries:
        for tag in (STAGE_TAG, ASIDE_TAG, LEGACY_TAG):
            if e.name.startswith(f".{resolved.name}{tag}") and _stale(Path(e.path), tag):
                if tag == ASIDE_TAG and parent == resolved.parent and not os.path.lexists(resolved):
                    with contextlib.suppress(OSError):
                        os.rename(e.path, resolved)
                        break
                shutil.rmtree(e.path, ignore_errors=True)
                removed.append(Path(e.path))
                break
    return removed


@dataclass(frozen=True)
class OutputReport:
    """What a committed output did, paths as the caller gave the target."""

    written: list[Path]  # every file written, the manifest included
    removed: list[Path] = field(default_factory=list)  # owned files of the earlier output no longer written
    kept: list[Path] = field(default_factory=list)  # files in the folder the tool does not own, untouched


ExportReport = OutputReport


@dataclass(frozen=True)
class _Plan:
    empty: bool
    stale: list[str]  # owned, unedited, no longer written: removed
    kept: list[str]  # not owned (or edited and no longer written): left alone


def _plan(target, resolved: Path, names: list[str], force: bool, command: Optional[str] = None,
          flag: str = "--out") -> _Plan:
    """Check the target against the files to be written; raise :class:`OutputTargetError` if it must be refused."""
    present = sorted(os.listdir(resolved)) if resolved.is_dir() else []
    if not present:
        return _Plan(True, [], [])
    previous = read_manifest(resolved)
    owned = dict(previous["files"]) if previous else {}
    if previous is not None and command is not None and previous.get("command", command) != command:
        # Another command owns these files: replacing its output would delete them, even with --force.
        raise OutputTargetError(f"{flag} {target}: holds an 'hsv {previous.get('command')}' "
                                f"{'export' if str(previous.get('command')).startswith('export') else 'output'}; "
                                f"an 'hsv {command}' output would remove its files; choose another folder")
    if previous is None and not force:
        raise OutputTargetError(f"{flag} {target}: folder is not empty and is not an hsv export or output (no valid "
                                f"{MANIFEST}); choose a new or empty folder, or add --force to add the "
                                f"files (other files are kept)")
    edited = [n for n in owned if os.path.lexists(resolved / n) and not _owned_unchanged(resolved / n, owned[n])]
    if edited and not force:
        raise OutputTargetError(f"{flag} {target}: {len(edited)} file(s) of the earlier output were edited since "
                                f"({', '.join(edited[:3])}{', ...' if len(edited) > 3 else ''}); "
                                f"add --force to replace them, or write elsewhere")
    clashes = [n for n in names if os.path.lexists(resolved / n) and n not in owned]
    if clashes:
        raise OutputTargetError(f"{flag} {target}: would overwrite {len(clashes)} file(s) hsv did not write "
                                f"({', '.join(clashes[:3])}{', ...' if len(clashes) > 3 else ''}); "
                                f"move them away or choose another folder")
    stale = [n for n in owned if n not in names and n not in edited and os.path.lexists(resolved / n)]
    kept = [n for n in present if n not in names and n != MANIFEST and n not in stale]
    return _Plan(False, stale, kept)


def _link_into(src: Path, dst: Path) -> None:
    """``dst`` the same file(s) as ``src``: hard links, links recreated as links, folders rebuilt."""
    st = os.lstat(src)
    if stat.S_ISLNK(st.st_mode):
        os.symlink(os.readlink(src), dst)
    elif stat.S_ISDIR(st.st_mode):
        shutil.copytree(src, dst, symlinks=True, copy_function=lambda s, d: os.link(s, d, follow_symlinks=False))
    else:
        os.link(src, dst, follow_symlinks=False)


def _holds_cwd(folder: Path) -> bool:
    """``folder`` is the working folder or holds it (it is never moved away from under the user)."""
    try:
        return Path.cwd().resolve().is_relative_to(folder)
    except OSError:
        return False


_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders in one ``renameat2(RENAME_EXCHANGE)``; False where the system has none."""
    import ctypes  # noqa: PLC0415 - start-up time: only a replacing commit needs it (~7 ms)
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EBUSY, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _move_file(src: Path, dst: Path) -> None:
    """Atomic replace of ``dst`` (never through a link); across filesystems, copied in beside it first."""
    try:
        os.replace(src, dst)
    except OSError as err:
        if err.errno != errno.EXDEV:
            raise
        with new_file(dst) as f, open(src, "rb") as s:
            shutil.copyfileobj(s, f)


@dataclass
class StagedOutput:
    """A staging folder beside the target; write into :attr:`path`, then :meth:`commit` or :meth:`discard`.

    Also a context manager: the stage is discarded if the block raises (and after it, if not committed).
    """

    target: Path  # as the caller gave it (for messages)
    resolved: Path
    path: Path  # the staging folder
    force: bool
    previous: Optional[dict]  # manifest of the output already in the target, if any
    command: Optional[str] = None
    flag: str = "--out"
    mode: int = 0o755  # the folder's mode once moved in
    committed: bool = False

    def __enter__(self) -> "StagedOutput":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.committed:
            self.discard()
        if _about(exc, self.path.absolute(), self.resolved):
            raise write_error(exc, self.target, self.flag) from None

    def final(self, path) -> Path:
        """Where ``path`` (inside the stage) is once committed, as the caller named the target."""
        return Path(self.target) / Path(path).relative_to(self.path)

    def discard(self) -> None:
        """Remove the staging folder; the target is untouched."""
        shutil.rmtree(self.path, ignore_errors=True)

    def commit(self, manifest: Optional[dict] = None) -> OutputReport:
        """Move the staged output into the target; ``manifest`` (without ``files``) is completed and written last.

        Parameters
        ----------
        manifest : dict, optional
            Tool version and parameters to record; ``format``, ``command`` and ``files`` are filled in here.
        """
        try:
            return self._commit(manifest)
        except OutputLocationError:
            raise
        except OSError as err:  # the move into the target: the I/O edge of every folder output
            raise write_error(err, self.target, self.flag) from None

    def _commit(self, manifest: Optional[dict]) -> OutputReport:
        try:
            names = sorted(os.listdir(self.path))
            if MANIFEST in names:
                raise ValueError(f"the output may not write its own {MANIFEST}")
            manifest = dict(manifest or {})
            if self.command and "command" not in manifest:
                manifest = {"command": self.command, **manifest}
            doc = {"format": MANIFEST_FORMAT, **manifest, "files": {n: sha256_file(self.path / n) for n in names}}
            write_file(self.path / MANIFEST, json.dumps(doc, indent=2) + "\n")
            os.chmod(self.path, self.mode)
            # Re-check: the folder may have changed while the files were generated.
            check_output_target(self.target, self.flag)
            plan = _plan(self.target, self.resolved, names, self.force, self.command, self.flag)
            written = [self.target / n for n in names + [MANIFEST]]
            kept = [self.target / n for n in plan.kept]
            if (not os.path.lexists(self.resolved) or plan.empty) and self._rename_in():
                return OutputReport(written)
            removed = [self.target / n for n in plan.stale]
            if not self._swap_in(plan):
                self._move_in(names, plan)
            return OutputReport(written, removed, kept)
        finally:
            self.committed = True
            self.discard()

    def _rename_in(self) -> bool:
        """Move the stage onto a missing or empty target in one rename; False if the OS refuses."""
        try:
            if os.path.lexists(self.resolved) and _holds_cwd(self.resolved):
                return False
            self.resolved.parent.mkdir(parents=True, exist_ok=True)
            os.rename(self.path, self.resolved)  # replaces an empty folder on POSIX
            return True
        except OSError:  # e.g. the target is a mount point, or was filled meanwhile
            self.resolved.mkdir(parents=True, exist_ok=True)
            return False

    def _swap_in(self, plan: _Plan) -> bool:
        """Replace the earlier output as a whole (the user's files linked in); False if impossible here."""
        if self.path.parent != self.resolved.parent or _holds_cwd(self.resolved):
            return False  # never move the working folder (or a folder holding it) away from under the user
        with contextlib.suppress(OSError):
            os.chmod(self.path, stat.S_IMODE(os.stat(self.resolved).st_mode))
        try:
            for n in plan.kept:
                _link_into(self.resolved / n, self.path / n)
        except OSError:  # no hard links here (or across filesystems): move the files in instead
            for n in plan.kept:
                p = self.path / n
                if os.path.isdir(p) and not os.path.islink(p):
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    with contextlib.suppress(OSError):
                        os.unlink(p)
            return False
        old = self.path
        if not _exchange(self.path, self.resolved):
            old = self.resolved.with_name(stage_name(self.resolved, tag=ASIDE_TAG))
            try:
                os.rename(self.resolved, old)
            except OSError:
                return False
            try:
                os.rename(self.path, self.resolved)
            except OSError:
                os.rename(old, self.resolved)
                raise
        # Files the user added to the old folder while the new output was written: moved over, never lost.
        linked = set(plan.kept) | set(os.listdir(self.resolved))
        for n in os.listdir(old):
            if n not in linked and n not in plan.stale:
                with contextlib.suppress(OSError):
                    os.rename(old / n, self.resolved / n)
        shutil.rmtree(old, ignore_errors=True)
        return True

    def _move_in(self, names: list[str], plan: _Plan) -> None:
        """Move the files in one by one (each atomic), the manifest last; remove stale owned files."""
        for n in names:
            _move_file(self.path / n, self.resolved / n)
        for n in plan.stale:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.resolved / n)
        _move_file(self.path / MANIFEST, self.resolved / MANIFEST)


def open_output(target, names: Optional[list[str]] = None, force: bool = False, command: Optional[str] = None,
                flag: str = "--out") -> StagedOutput:
    """Check ``target`` and create the staging folder beside it, before any work.

    Parameters
    ----------
    target : path
        Output folder as the user gave it.
    names : list of str, optional
        File names the output will write, if known in advance (checked now as well as at commit).
    force : bool
        Accept a non-empty folder that is not an output of the tool, and replace edited owned files.
    command : str, optional
        The command writing (``"simulate"``, ``"export-c"``, ...), recorded in the manifest; a folder
        that holds another command's output is refused (its files would be removed), whatever ``force``.
    flag : str
        How messages name the option.

    Raises
    ------
    OutputTargetError
        The target can never be an output folder, or writing it would destroy something.
    """
    try:
        resolved = check_output_target(target, flag)
        target = Path(target)
        _plan(target, resolved, list(names or []), force, command, flag)
        anchor = resolved.parent
        while not os.path.lexists(anchor):
            anchor = anchor.parent
        clean_stale_stages(resolved, anchor)
        staging = anchor / stage_name(resolved)
    except OutputLocationError:
        raise
    except OSError as err:  # a name too long, a folder that cannot be listed, ...: the path is the input
        raise OutputTargetError(f"{flag} {target}: {err.strerror or err}; nothing was written") from None
    try:
        os.mkdir(staging, 0o700)  # private while it is written: nobody else can plant a link in it
    except OSError as err:
        raise OutputTargetError(f"{flag} {target}: cannot write in {anchor} ({err.strerror or err})") from None
    mask = os.umask(0)
    os.umask(mask)
    return StagedOutput(target, resolved, staging, force, read_manifest(resolved) if resolved.is_dir() else None,
                        command, flag, 0o777 & ~mask)


def prepare_export(target, names: Optional[list[str]] = None, force: bool = False,
                   command: Optional[str] = None) -> StagedOutput:
    """:func:`open_output` under the name the export commands use."""
    return open_output(target, names, force, command)
