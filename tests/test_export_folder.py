"""hsv export-c never destroys: refusals before any work, staged writes, only owned files replaced."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hsv_casadi.export.c_library as export
from hsv_casadi.cli import main
from hsv_casadi.export.c_library import EXPORT_FILES, export_c
from hsv_casadi.core.output_folder import MANIFEST, ExportTargetError, prepare_export, read_manifest, sha256_file


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` with its bytes (folders as None): equal snapshots mean nothing changed."""
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


def cli(args, cwd=None):
    """Run ``python -m hsv_casadi.cli`` as a user would; return (exit code, stdout, stderr lines)."""
    res = subprocess.run([sys.executable, "-m", "hsv_casadi.cli", *args], capture_output=True, text=True, cwd=cwd)
    return res.returncode, res.stdout, res.stderr.splitlines()


@pytest.fixture(scope="module")
def pristine_export(tmp_path_factory):
    out = tmp_path_factory.mktemp("pristine") / "export"
    export_c(out)
    return out


@pytest.fixture
def previous_export(pristine_export, tmp_path):
    """A copy of a real export (its manifest hashes stay valid)."""
    out = tmp_path / "exp"
    shutil.copytree(pristine_export, out)
    return out


def test_a_users_folder_is_refused_with_one_line(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "README.md").write_text("mine\n")
    before = snapshot(tmp_path)
    code, out, err = cli(["export-c", "--out", str(d)])
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("hsv export-c: error: --out ") and "not an hsv export" in err[0] and "--force" in err[0]
    assert "Traceback" not in "".join(err) and out == ""
    assert snapshot(tmp_path) == before  # README intact, no staging folder left beside it


@pytest.mark.parametrize("force", [False, True])
def test_root_a_file_and_an_unwritable_parent_are_refused(tmp_path, capsys, force):
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    targets = ["/", str(tmp_path / ".." / ".." / ".." / ".." / ".." / ".." / ".."), str(a_file),
               str(a_file / "sub"), "/proc/hsv-export-test/out"]  # /proc refuses new folders even to root
    reasons = ["filesystem root", "filesystem root", "is a file", "is a file", "cannot write in /proc"]
    for target, reason in zip(targets, reasons):
        assert main(["export-c", "--out", target] + (["--force"] if force else [])) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and reason in err[0], (target, err)
    assert a_file.read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


def test_dot_in_a_project_folder_is_refused(tmp_path):
    (tmp_path / "README.md").write_text("the project's README\n")
    (tmp_path / "pyproject.toml").write_text("[project]\n")
    before = snapshot(tmp_path)
    code, _, err = cli(["export-c", "--out", "."], cwd=tmp_path)
    assert code == 2 and len(err) == 1 and "not an hsv export" in err[0]
    assert snapshot(tmp_path) == before


def test_target_is_checked_before_any_generation(tmp_path, monkeypatch):
    def must_not_run(*args, **kwargs):
        raise AssertionError("generation started before the target was checked")

    monkeypatch.setattr(export, "_write_export", must_not_run)
    (tmp_path / "mine.txt").write_text("mine")
    with pytest.raises(ExportTargetError, match="not an hsv export"):
        export_c(tmp_path)
    with pytest.raises(ExportTargetError, match="filesystem root"):
        export_c("/")


def test_the_parameter_set_is_checked_and_made_a_tuple_of_names_before_any_generation(tmp_path, monkeypatch):
    """The plant's uncertain parameters reach the generator as the registry's tuple (one name or a list is
    accepted); a duplicate is refused before the folder is created."""
    from hsv_casadi.core.errors import InputRangeError

    given = []

    class Stop(Exception):
        pass

    def capture(path, settings, params, aero, controller, kind_settings, scenario, parameters):
        given.append(parameters)
        raise Stop

    monkeypatch.setattr(export, "_write_export", capture)
    for parameters, expected in ((["eps_CL_alpha", "eps_mass"], ("eps_CL_alpha", "eps_mass")),
                                 ("eps_mass", ("eps_mass",))):
        with pytest.raises(Stop):
            export_c(tmp_path / "out", parameters=parameters)
        assert given.pop() == expected  # a list would not equal the tuple
    with pytest.raises(InputRangeError, match="given twice"):
        export_c(tmp_path / "twice", parameters=("eps_CL_alpha", "eps_CL_alpha"))
    assert not given and not (tmp_path / "twice").exists()


def test_reexport_over_a_previous_export_keeps_the_users_files(previous_export, capsys):
    (previous_export / "notes.txt").write_text("my notes")
    (previous_export / "build").mkdir()
    (previous_export / "build" / "keep.o").write_text("object")
    elsewhere = previous_export.parent / "elsewhere"  # a user's link to a folder outside: kept a link, never followed
    elsewhere.mkdir()
    (elsewhere / "big.dat").write_text("data")
    (previous_export / "build" / "data").symlink_to(elsewhere, target_is_directory=True)
    old_manifest = read_manifest(previous_export)
    assert main(["export-c", "--out", str(previous_export)]) == 0
    out = capsys.readouterr().out.splitlines()
    written = [line.removeprefix("wrote ") for line in out if line.startswith("wrote ")]
    assert written == [str(previous_export / n) for n in list(EXPORT_FILES) + [MANIFEST]]  # exactly these
    assert "left 2 other file(s)" in "\n".join(out)
    assert (previous_export / "notes.txt").read_text() == "my notes"
    assert (previous_export / "build" / "keep.o").read_text() == "object"
    assert (previous_export / "build" / "data").is_symlink() and os.readlink(previous_export / "build" / "data") == str(elsewhere)
    assert sorted(p.name for p in elsewhere.iterdir()) == ["big.dat"]
    manifest = read_manifest(previous_export)
    assert manifest["files"] == old_manifest["files"]  # same parameters, same files
    assert all(sha256_file(previous_export / n) == h for n, h in manifest["files"].items())
    assert not [p for p in previous_export.parent.iterdir() if "hsv-export-" in p.name]


def test_an_edited_export_file_needs_force(previous_export, capsys):
    (previous_export / "hsv_api.h").write_text("/* my edit */\n")
    assert main(["export-c", "--out", str(previous_export)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "edited" in err[0] and "hsv_api.h" in err[0]
    assert (previous_export / "hsv_api.h").read_text() == "/* my edit */\n"
    assert main(["export-c", "--out", str(previous_export), "--force"]) == 0
    assert sha256_file(previous_export / "hsv_api.h") == read_manifest(previous_export)["files"]["hsv_api.h"]


def test_a_file_edited_during_an_export_without_force_is_not_overwritten(previous_export, capsys, monkeypatch):
    """The race: the folder is checked before the work, but the user edits an exported file while the export is
    generated.  The commit re-checks without --force and refuses (one line, exit 2); the edit survives, and no
    staging folder is left.  With --force the same race replaces the file."""
    from hsv_casadi.core.output_folder import StagedOutput

    original = StagedOutput.commit

    def edit_then_commit(self, manifest=None):
        (previous_export / "hsv_api.h").write_text("/* edited during the export */\n")
        return original(self, manifest)

    monkeypatch.setattr(StagedOutput, "commit", edit_then_commit)
    assert main(["export-c", "--out", str(previous_export)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "edited" in err[0] and "hsv_api.h" in err[0] and "--force" in err[0], err
    assert (previous_export / "hsv_api.h").read_text() == "/* edited during the export */\n"
    assert not [p for p in previous_export.parent.iterdir() if "hsv-export-" in p.name]
    assert main(["export-c", "--out", str(previous_export), "--force"]) == 0
    assert sha256_file(previous_export / "hsv_api.h") == read_manifest(previous_export)["files"]["hsv_api.h"]


def test_staged_commit_rechecks_an_edit_made_after_the_folder_was_checked(tmp_path):
    """The same race on the library API: prepare_export (no force) passes, an owned file is edited, commit refuses."""
    target = tmp_path / "out"
    stage = prepare_export(target)
    (stage.path / "a.txt").write_text("a")
    stage.commit({"tool": "test"})
    stage = prepare_export(target)  # unedited earlier output: accepted
    (stage.path / "a.txt").write_text("new a")
    (target / "a.txt").write_text("my edit")
    with pytest.raises(ExportTargetError, match="edited"):
        stage.commit({"tool": "test"})
    assert (target / "a.txt").read_text() == "my edit"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the stage is gone


def test_force_adds_the_export_and_keeps_the_users_files(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "mine.txt").write_text("mine")
    assert main(["export-c", "--out", str(d), "--force"]) == 0
    assert (d / "mine.txt").read_text() == "mine"
    assert sorted(read_manifest(d)["files"]) == sorted(EXPORT_FILES)
    assert "left 1 other file(s)" in capsys.readouterr().out


def test_force_never_overwrites_a_file_hsv_did_not_write(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "README.md").write_text("mine\n")
    before = snapshot(tmp_path)
    assert main(["export-c", "--out", str(d), "--force"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "hsv did not write" in err[0] and "README.md" in err[0]
    assert snapshot(tmp_path) == before


def test_a_failed_export_leaves_the_previous_one_untouched(previous_export, capsys):
    (previous_export / "notes.txt").write_text("my notes")
    before = snapshot(previous_export.parent)
    assert main(["export-c", "--out", str(previous_export), "--set", "elevator_limit=1e-6"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "elevator" in err[0], err
    assert snapshot(previous_export.parent) == before  # no file rewritten, no staging folder left


def test_staging_discards_on_failure_and_removes_only_stale_owned_files(tmp_path):
    target = tmp_path / "out"
    stage = prepare_export(target)
    (stage.path / "a.txt").write_text("a")
    (stage.path / "b.txt").write_text("b")
    report = stage.commit({"tool": "test"})
    assert [p.name for p in report.written] == ["a.txt", "b.txt", MANIFEST] and not report.removed
    assert oct(target.stat().st_mode & 0o777) != oct(0o700)  # not mkdtemp's private mode
    (target / "b.txt").write_text("edited")  # an edited owned file is the user's work now
    (target / "mine.txt").write_text("mine")
    stage = prepare_export(target, force=True)
    (stage.path / "c.txt").write_text("c")
    report = stage.commit({"tool": "test"})
    assert [p.name for p in report.removed] == ["a.txt"]  # unedited and no longer written
    assert sorted(p.name for p in report.kept) == ["b.txt", "mine.txt"]
    assert sorted(p.name for p in target.iterdir()) == sorted(["b.txt", "c.txt", "mine.txt", MANIFEST])
    assert json.loads((target / MANIFEST).read_text())["files"] == {"c.txt": sha256_file(target / "c.txt")}
    before = snapshot(tmp_path)
    with pytest.raises(RuntimeError):
        with_failure = prepare_export(target)
        try:
            (with_failure.path / "c.txt").write_text("half-written")
            raise RuntimeError("generation failed")
        except BaseException:
            with_failure.discard()
            raise
    assert snapshot(tmp_path) == before


def test_a_foreign_manifest_is_not_an_export(tmp_path):
    (tmp_path / MANIFEST).write_text(json.dumps({"files": {"x": "0"}}))  # no format tag
    assert read_manifest(tmp_path) is None
    with pytest.raises(ExportTargetError, match="not an hsv export"):
        prepare_export(tmp_path)
    (tmp_path / MANIFEST).write_text("{not json")
    assert read_manifest(tmp_path) is None
    assert os.listdir(tmp_path) == [MANIFEST]


def test_one_kind_of_export_never_removes_another(tmp_path, capsys):
    """export-fmu into an export-c folder (or back) is refused before any work, even with --force."""
    out = tmp_path / "both"
    assert main(["export-c", "--out", str(out)]) == 0
    before = snapshot(out)
    capsys.readouterr()
    for extra in ([], ["--force"]):
        assert main(["export-fmu", "--out", str(out), "--nominal", "--duration", "1", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "'hsv export-c' export" in err[0]
        assert snapshot(out) == before
