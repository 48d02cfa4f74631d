"""Write a generated folder without destroying anything: stage aside, check ownership, then move in.

:func:`prepare_export` checks the target before any generation work and creates the staging
folder beside it; the caller writes every file into ``staging.path``; :meth:`StagedExport.commit`
moves them into place only then.  The rules:

* The target must not be the filesystem root or an existing file, and its parent (or nearest
  existing ancestor) must accept a new folder: the staging folder is created there as the probe,
  so an unwritable location is refused at once, whatever the user id (``os.access`` lies to root).
* A target that does not exist, or is empty, receives the staging folder by one ``rename``
  (atomic on POSIX).
* A non-empty target must be a previous export: it holds the manifest (:data:`MANIFEST`) listing
  every file the tool wrote, with its SHA-256 and the tool version.  Those files are *owned*.
  Anything else in the folder belongs to the user and is never overwritten, moved or deleted.
* Without ``force``: refused if the target is non-empty and not an export, or if an owned file was
  edited since (its hash differs), or if a file to be written exists and is not owned.
  With ``force``: a non-empty non-export folder is accepted and edited owned files are replaced;
  a user's file with the name of a file to be written is still refused (remove or rename it).
* Into a previous export the files are moved one by one (each ``os.replace`` is atomic), the
  manifest last; owned files the new export no longer writes are removed if unedited.

Every refusal raises :class:`ExportTargetError`, one line naming the folder and the reason.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .errors import HsvError

#: Name of the manifest file an export writes into its folder.
MANIFEST = "hsv-export.json"
#: Format tag stored in the manifest, so that a foreign file with the same name is not taken for one.
MANIFEST_FORMAT = "hsv-casadi export manifest 1"


class ExportTargetError(HsvError, ValueError):
    """The output folder cannot receive the export without destroying something; nothing was written."""


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_manifest(folder: Path) -> Optional[dict]:
    """The manifest of a previous export in ``folder``, or ``None`` if there is none or it is not one of ours."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or not isinstance(doc.get("files"), dict):
        return None
    return doc


@dataclass
class ExportReport:
    """What a committed export did, paths as the caller gave the target."""

    written: list[Path]  # every file written, the manifest included
    removed: list[Path] = field(default_factory=list)  # owned files of the previous export no longer written
    kept: list[Path] = field(default_factory=list)  # files in the folder the tool does not own, untouched


@dataclass
class StagedExport:
    """A staging folder beside the target; write into :attr:`path`, then :meth:`commit` or :meth:`discard`."""

    target: Path  # as the caller gave it (for messages)
    resolved: Path
    path: Path  # the staging folder
    force: bool
    previous: Optional[dict]  # manifest of the export already in the target, if any

    def discard(self) -> None:
        """Remove the staging folder; the target is untouched."""
        shutil.rmtree(self.path, ignore_errors=True)

    def commit(self, manifest: dict) -> ExportReport:
        """Move the staged files into the target; ``manifest`` (without ``files``) is completed and written last.

        Parameters
        ----------
        manifest : dict
            Tool version and parameters to record; ``format`` and ``files`` are filled in here.
        """
        try:
            names = sorted(p.name for p in self.path.iterdir())
            if MANIFEST in names:
                raise ValueError(f"the export may not write its own {MANIFEST}")
            doc = {"format": MANIFEST_FORMAT, **manifest,
                   "files": {n: sha256_file(self.path / n) for n in names}}
            (self.path / MANIFEST).write_text(json.dumps(doc, indent=2) + "\n")
            # Re-check: the folder may have changed while the files were generated.
            plan = _plan(self.target, self.resolved, names, self.force)
            written = [self.target / n for n in names + [MANIFEST]]
            if not self.resolved.exists() or plan.empty:
                if _rename_dir(self.path, self.resolved):
                    return ExportReport(written)
            removed = []
            for n in names:
                _move_file(self.path / n, self.resolved / n)
            for n in plan.stale:
                (self.resolved / n).unlink(missing_ok=True)
                removed.append(self.target / n)
            _move_file(self.path / MANIFEST, self.resolved / MANIFEST)
            return ExportReport(written, removed, [self.target / n for n in plan.kept])
        finally:
            self.discard()


@dataclass
class _Plan:
    empty: bool
    stale: list[str]  # owned, unedited, no longer written: removed
    kept: list[str]  # not owned (or edited and no longer written): left alone


def _move_file(src: Path, dst: Path) -> None:
    """Atomic replace of ``dst``; across filesystems (target a mount point), copy beside it first."""
    try:
        os.replace(src, dst)
    except OSError as err:
        if err.errno != errno.EXDEV:
            raise
        tmp = dst.with_name(f".{dst.name}.hsv-export.tmp")
        shutil.copyfile(src, tmp)
        os.replace(tmp, dst)


def _rename_dir(staging: Path, target: Path) -> bool:
    """Move the staging folder onto a missing or empty target in one rename; False if the OS refuses."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        os.rename(staging, target)  # replaces an empty folder on POSIX
        return True
    except OSError:  # e.g. the target is the working folder or a mount point: fall back to file moves
        target.mkdir(parents=True, exist_ok=True)
        return False


def _plan(target: Path, resolved: Path, names: list[str], force: bool, command: Optional[str] = None) -> _Plan:
    """Check the target against the files to be written; raise :class:`ExportTargetError` if it must be refused."""
    if resolved == Path(resolved.anchor):
        raise ExportTargetError(f"--out {target}: refusing to write an export into the filesystem root")
    if resolved.exists() and not resolved.is_dir():
        raise ExportTargetError(f"--out {target}: is a file, not a folder; choose a new or empty folder")
    present = sorted(p.name for p in resolved.iterdir()) if resolved.is_dir() else []
    if not present:
        return _Plan(True, [], [])
    previous = read_manifest(resolved)
    owned = dict(previous["files"]) if previous else {}
    if previous is not None and command is not None and previous.get("command", command) != command:
        # Another kind of export owns these files: replacing it would delete them, even with --force.
        raise ExportTargetError(f"--out {target}: holds an 'hsv {previous.get('command')}' export; an 'hsv {command}' "
                                f"export would remove its files; choose another folder")
    if previous is None and not force:
        raise ExportTargetError(f"--out {target}: folder is not empty and is not an hsv export (no valid {MANIFEST}); "
                                f"choose a new or empty folder, or add --force to add the export's files "
                                f"(other files are kept)")
    edited = [n for n in owned if (resolved / n).is_file() and sha256_file(resolved / n) != owned[n]]
    if edited and not force:
        raise ExportTargetError(f"--out {target}: {len(edited)} file(s) of the previous export were edited since "
                                f"({', '.join(edited[:3])}{', ...' if len(edited) > 3 else ''}); "
                                f"add --force to replace them, or export elsewhere")
    clashes = [n for n in names if (resolved / n).exists() and n not in owned]
    if clashes:
        raise ExportTargetError(f"--out {target}: would overwrite {len(clashes)} file(s) hsv did not write "
                                f"({', '.join(clashes[:3])}{', ...' if len(clashes) > 3 else ''}); "
                                f"move them away or choose another folder")
    stale = [n for n in owned if n not in names and n not in edited and (resolved / n).is_file()]
    kept = [n for n in present if n not in names and n != MANIFEST and n not in stale]
    return _Plan(False, stale, kept)


def prepare_export(target, names: Optional[list[str]] = None, force: bool = False,
                   command: Optional[str] = None) -> StagedExport:
    """Check ``target`` and create the staging folder beside it, before any generation work.

    Parameters
    ----------
    target : path
        Output folder as the user gave it.
    names : list of str, optional
        File names the export will write, if known in advance (checked now as well as at commit).
    force : bool
        Accept a non-empty folder that is not an export, and replace edited owned files.
    command : str, optional
        The export's kind (``"export-c"``, ``"export-fmu"``), recorded in its manifest; a folder that
        holds another kind of export is refused (its files would be removed), whatever ``force``.

    Raises
    ------
    ExportTargetError
        If the export would destroy something or the location cannot be written.
    """
    target = Path(target)
    resolved = target.expanduser().resolve()
    _plan(target, resolved, list(names or []), force, command)
    anchor = resolved.parent
    while not anchor.exists():
        anchor = anchor.parent
    if not anchor.is_dir():
        raise ExportTargetError(f"--out {target}: {anchor} is a file, not a folder")
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{resolved.name}.hsv-export-", dir=anchor))
    except OSError as err:
        raise ExportTargetError(f"--out {target}: cannot write in {anchor} ({err.strerror or err})") from None
    mask = os.umask(0)
    os.umask(mask)
    staging.chmod(0o777 & ~mask)  # mkdtemp makes it private; the export gets the usual folder mode
    return StagedExport(target, resolved, staging, force, read_manifest(resolved) if resolved.is_dir() else None)
