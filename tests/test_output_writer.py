"""Every command that writes goes through one output writer: links are never followed, a user's files are
never replaced, an output is written completely or not at all, refusals come before any work."""
import os
import subprocess
import sys
import time
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

from hsv_casadi.cli import main

SIMULATE = ["simulate", "--duration", "1", "--nominal", "--quiet"]
TRIM_MAP = ["trim-map", "--nV", "2", "--nh", "2", "--quiet"]
COMPARE = ["compare-allocation", "--duration", "1", "--quiet"]
EXPORT_C = ["export-c"]
EXPORT_FMU = ["export-fmu", "--nominal", "--duration", "1"]
MONTECARLO = ["montecarlo", "--runs", "1", "--duration", "1", "--workers", "1", "--quiet"]


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` (links not followed) with its bytes or link text and mtime."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = os.lstat(p)
        body = os.readlink(p) if p.is_symlink() else (None if p.is_dir() else p.read_bytes())
        out[str(p.relative_to(folder))] = (body, st.st_mtime_ns if not p.is_dir() else None)
    return out


def stages(parent: Path) -> list:
    """Staging folders (and folders set aside) of the output writer left in ``parent``."""
    return [p.name for p in parent.iterdir() if ".hsv-stage-" in p.name or ".hsv-old-" in p.name
            or ".hsv-export-" in p.name]


def one_line_refusal(capsys, code, after_work=False) -> str:
    """The one error line of exit 2 (``after_work``: the command's progress lines before it are not counted)."""
    err = capsys.readouterr().err.strip().splitlines()
    if after_work:
        err = [line for line in err if ": error:" in line]
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], (code, err)
    return err[0]


@pytest.fixture
def victim(tmp_path):
    """A file outside every output folder; ``check()`` asserts its bytes and mtime never changed."""
    path = tmp_path / "victim.txt"
    path.write_bytes(b"precious data\n")
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))

    class Victim:
        def __init__(self):
            self.path = path

        def check(self):
            assert path.read_bytes() == b"precious data\n" and path.stat().st_mtime_ns == 1_000_000_000
    return Victim()


def _planted(tmp_path, victim, name):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(victim.path, out / name)
    return out


def _never_through_the_link(capsys, code, out, name, victim):
    victim.check()
    if code != 2:
        assert code in (0, 1) and not (out / name).is_symlink(), f"{name}: still a link after exit {code}"
    else:
        one_line_refusal(capsys, code, after_work=True)


@pytest.mark.parametrize("name,plots", [("metrics.json", False), ("histories.npz", False),
                                        ("uncertainty.csv", False), ("study.toml", False),
                                        ("tracking_errors.png", True), ("metrics.json", True)])
def test_simulate_never_writes_through_a_planted_link(tmp_path, capsys, victim, name, plots):
    out = _planted(tmp_path, victim, name)
    code = main([*SIMULATE, "--out", str(out), *([] if plots else ["--no-plots"])])
    _never_through_the_link(capsys, code, out, name, victim)


def test_linearize_refuses_a_link_at_its_output_file(tmp_path, capsys, victim):
    for suffix in (".npz", ".json", ".mat"):
        link = tmp_path / f"lin{suffix}"
        os.symlink(victim.path, link)
        code = main(["linearize", "--out", str(link)])
        assert "symbolic link" in one_line_refusal(capsys, code)
        victim.check()
        assert link.is_symlink()


def test_linearize_writes_a_new_file_without_leaving_temporaries(tmp_path, capsys):
    assert main(["linearize", "--json", "--out", str(tmp_path / "l.npz")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.npz"]


@pytest.mark.parametrize("name", ["trim_map.npz", "trim_map.json", "trim_map.png"])
def test_trim_map_never_writes_through_a_planted_link(tmp_path, capsys, victim, name):
    out = _planted(tmp_path, victim, name)
    code = main([*TRIM_MAP, "--out", str(out)])
    _never_through_the_link(capsys, code, out, name, victim)


@pytest.mark.parametrize("name", ["comparison.json", "closed_loop.png"])
def test_compare_allocation_never_writes_through_a_planted_link(tmp_path, capsys, victim, name):
    out = _planted(tmp_path, victim, name)
    code = main([*COMPARE, "--out", str(out)])
    _never_through_the_link(capsys, code, out, name, victim)


@pytest.mark.parametrize("name,force", [("Makefile", False), ("Makefile", True), ("hsv_api.h", True),
                                        (".Makefile.hsv-export.tmp", True)])
def test_export_c_never_writes_through_a_planted_link(tmp_path, capsys, victim, name, force):
    out = _planted(tmp_path, victim, name)
    code = main([*EXPORT_C, "--out", str(out), *(["--force"] if force else [])])
    victim.check()
    if code == 0:
        assert not (out / "Makefile").is_symlink() and (out / "Makefile").read_text().strip()
    else:
        one_line_refusal(capsys, code, after_work=True)


@pytest.mark.parametrize("argv", [EXPORT_C, EXPORT_FMU])
def test_an_export_across_filesystems_never_writes_through_a_planted_temporary(tmp_path, capsys, monkeypatch, victim,
                                                                               argv):
    """Where the output cannot be renamed in (another filesystem: rename and hard links fail with EXDEV), the
    files are copied in; a link planted at the copy's temporary name is never written through."""
    import errno
    real_replace, real_rename = os.replace, os.rename
    out = tmp_path / "out"

    def cross_device(real):
        def move(src, dst, *args, **kwargs):
            if (Path(dst).parent == out and Path(src).parent != out) or Path(dst) == out:
                raise OSError(errno.EXDEV, "Invalid cross-device link", str(dst))
            return real(src, dst, *args, **kwargs)
        return move

    def no_link(*args, **kwargs):
        raise OSError(errno.EXDEV, "Invalid cross-device link")

    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    first = "Makefile" if argv is EXPORT_C else "hsv_plant.fmu"
    os.symlink(victim.path, out / f".{first}.hsv-export.tmp")
    monkeypatch.setattr(os, "replace", cross_device(real_replace))
    monkeypatch.setattr(os, "rename", cross_device(real_rename))
    monkeypatch.setattr(os, "link", no_link)
    code = main([*argv, "--out", str(out), "--force"])
    monkeypatch.undo()
    victim.check()
    if code == 0:
        assert not (out / first).is_symlink() and (out / first).stat().st_size > 0
        assert (out / "notes.txt").read_text() == "mine\n"
    else:
        one_line_refusal(capsys, code, after_work=True)
    assert not stages(tmp_path)


def test_export_fmu_never_writes_through_a_planted_link(tmp_path, capsys, victim):
    out = _planted(tmp_path, victim, "hsv_plant.fmu")
    code = main([*EXPORT_FMU, "--out", str(out), "--force"])
    _never_through_the_link(capsys, code, out, "hsv_plant.fmu", victim)


@pytest.mark.parametrize("name", ["campaign.npz", "timing.json", "study.toml", "envelope.png"])
def test_montecarlo_never_writes_through_a_planted_link(tmp_path, capsys, victim, name):
    out = _planted(tmp_path, victim, name)
    code = main([*MONTECARLO, "--out", str(out)])
    victim.check()
    if code == 2:
        one_line_refusal(capsys, code, after_work=True)
    else:
        assert not (out / name).is_symlink()


def test_a_campaign_never_writes_through_a_planted_temporary(tmp_path, capsys, victim):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("timing.json", "campaign.npz"):
        os.symlink(victim.path, out / f".{name}.{os.getpid()}.tmp")
    code = main([*MONTECARLO, "--no-plots", "--out", str(out)])
    victim.check()
    if code == 2:
        assert "symbolic link" in one_line_refusal(capsys, code)
    else:
        assert (out / "timing.json").is_file() and not (out / "timing.json").is_symlink()
    from sims.campaign.storage import atomic_write
    os.symlink(victim.path, tmp_path / f".x.json.{os.getpid()}.tmp")
    atomic_write(tmp_path / "x.json", b"{}")
    victim.check()
    assert (tmp_path / "x.json").read_bytes() == b"{}"


def test_campaign_atomic_write_refuses_a_link(tmp_path, victim):
    from sims.campaign.storage import atomic_write
    os.symlink(victim.path, tmp_path / "campaign.npz")
    with pytest.raises(OSError, match="symbolic link"):
        atomic_write(tmp_path / "campaign.npz", b"new")
    victim.check()
    atomic_write(tmp_path / "fresh.json", b"{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.npz", "fresh.json", "victim.txt"]


@pytest.mark.parametrize("argv,name", [(SIMULATE + ["--no-plots"], "uncertainty.csv"),
                                       (TRIM_MAP, "trim_map.json")])
def test_a_users_file_is_not_replaced(tmp_path, capsys, argv, name):
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_text("the user's own table\n")
    before = snapshot(tmp_path)
    code = main([*argv, "--out", str(out)])
    line = one_line_refusal(capsys, code)
    assert str(out) in line
    assert snapshot(tmp_path) == before


def test_force_writes_beside_the_users_files_and_keeps_them(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes\n")
    inode = (out / "notes.txt").stat().st_ino
    assert main([*SIMULATE, "--no-plots", "--out", str(out)]) == 2
    capsys.readouterr()
    assert main([*SIMULATE, "--no-plots", "--out", str(out), "--force"]) == 0
    assert (out / "notes.txt").read_text() == "my notes\n" and (out / "notes.txt").stat().st_ino == inode
    assert (out / "metrics.json").is_file() and not stages(tmp_path)


@pytest.fixture
def previous_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*SIMULATE, "--out", str(out)]) == 0
    capsys.readouterr()
    (out / "notes.txt").write_text("kept\n")
    return out


def test_a_failure_midway_leaves_the_previous_output_as_it_was(previous_run, capsys, monkeypatch):
    before = snapshot(previous_run.parent)

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk)
    code = main([*SIMULATE, "--out", str(previous_run)])
    assert "No space left" in one_line_refusal(capsys, code, after_work=True)
    assert snapshot(previous_run.parent) == before
    monkeypatch.undo()
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full_disk)
    code = main([*SIMULATE, "--out", str(previous_run)])
    assert "No space left" in one_line_refusal(capsys, code, after_work=True)
    assert snapshot(previous_run.parent) == before and not stages(previous_run.parent)


def test_a_previous_output_is_replaced_as_a_whole(previous_run, capsys):
    """The new output is moved in by a folder rename: the folder is a new one, the user's file the same file."""
    folder_inode = previous_run.stat().st_ino
    notes_inode = (previous_run / "notes.txt").stat().st_ino
    assert main([*SIMULATE, "--no-plots", "--out", str(previous_run)]) == 0
    assert previous_run.stat().st_ino != folder_inode
    assert (previous_run / "notes.txt").stat().st_ino == notes_inode
    assert (previous_run / "notes.txt").read_text() == "kept\n"
    assert not (previous_run / "tracking_errors.png").exists()  # the old output's figures went with it
    assert not stages(previous_run.parent)


@pytest.mark.parametrize("argv", [SIMULATE + ["--no-plots"], TRIM_MAP, COMPARE, EXPORT_C, EXPORT_FMU, MONTECARLO,
                                  ["linearize"]])
def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code = main([*argv, "--out", ""])
    assert "empty" in one_line_refusal(capsys, code)
    assert list(tmp_path.iterdir()) == []


def _refuse(what):
    def refuse(*args, **kwargs):
        raise AssertionError(f"{what} started before --out was checked")
    return refuse


@pytest.mark.parametrize("kind", ["dangling", "loop", "link-to-folder"])
@pytest.mark.parametrize("argv", [SIMULATE, TRIM_MAP, COMPARE, EXPORT_C, MONTECARLO])
def test_a_link_as_the_output_folder_is_refused_before_any_work(tmp_path, capsys, monkeypatch, kind, argv):
    import importlib

    import hsv_casadi.export.c_library as c_library
    import sims.campaign
    import sims.compare_allocation
    import sims.scenarios
    monkeypatch.setattr(sims.scenarios, "simulate_scenario", _refuse("the simulation"))
    monkeypatch.setattr(importlib.import_module("trim.trim_map"), "trim_map", _refuse("the trim map"))
    monkeypatch.setattr(sims.compare_allocation, "run_comparison", _refuse("the comparison"))
    monkeypatch.setattr(c_library, "_write_export", _refuse("the export"))
    monkeypatch.setattr(sims.campaign, "run_campaign", _refuse("the campaign"))
    out = tmp_path / "out"
    if kind == "dangling":
        os.symlink(tmp_path / "elsewhere" / "new", out)
    elif kind == "loop":
        os.symlink(tmp_path / "other", out)
        os.symlink(out, tmp_path / "other")
    else:
        (tmp_path / "real").mkdir()
        os.symlink(tmp_path / "real", out)
    before = snapshot(tmp_path)
    code = main([*argv, "--out", str(out)])
    line = one_line_refusal(capsys, code)
    assert "link" in line and str(out) in line
    assert snapshot(tmp_path) == before


def test_a_link_loop_inside_the_path_is_refused(tmp_path, capsys, monkeypatch):
    import sims.scenarios
    monkeypatch.setattr(sims.scenarios, "simulate_scenario", _refuse("the simulation"))
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    code = main([*SIMULATE, "--out", str(tmp_path / "a" / "sub")])
    assert "link" in one_line_refusal(capsys, code)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_staging_folders_are_cleaned_on_the_next_write(tmp_path, capsys):
    from hsv_casadi.core.output_folder import stage_name
    out = tmp_path / "out"
    dead = tmp_path / stage_name(out, pid=_dead_pid())
    old = tmp_path / stage_name(out, pid=os.getppid())  # alive, but older than an hour
    live = tmp_path / stage_name(out, pid=os.getppid())  # alive and recent: another run writing now
    for d in (dead, old, live):
        d.mkdir()
        (d / "metrics.json").write_text("{}")
    hour_ago = time.time() - 3700
    os.utime(old, (hour_ago, hour_ago))
    assert main(["trim-map", "--nV", "2", "--nh", "2", "--quiet", "--out", str(out)]) == 0
    assert sorted(stages(tmp_path)) == [live.name]
    assert (out / "trim_map.npz").is_file()


def test_the_api_still_writes_into_a_plain_folder_the_same_bytes(tmp_path, capsys):
    """Callers of the Python API pass a folder; the files are those the command writes, byte for byte."""
    import dataclasses

    from sims.scenarios import save_results, simulate_scenario
    from sims.study import resolve_study
    assert main([*SIMULATE, "--no-plots", "--out", str(tmp_path / "cli")]) == 0
    study = resolve_study("paper-case2")
    scenario = dataclasses.replace(study.scenario, duration=1.0)
    options = dataclasses.replace(study.options, nominal=True)
    paths = save_results(simulate_scenario(scenario, options), tmp_path / "api")
    assert sorted(p.name for p in (tmp_path / "api").iterdir()) == ["histories.npz", "metrics.json",
                                                                   "uncertainty.csv"]
    assert all(Path(p).is_file() for p in paths.values())
    assert (tmp_path / "api" / "uncertainty.csv").read_bytes() == (tmp_path / "cli" / "uncertainty.csv").read_bytes()
    a, b = np.load(tmp_path / "api" / "histories.npz"), np.load(tmp_path / "cli" / "histories.npz")
    assert a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)


def test_without_an_exchange_the_old_folder_is_set_aside_and_a_killed_swap_is_undone(tmp_path, monkeypatch):
    """Where renameat2 has no exchange: old folder renamed aside, new moved in; an aside folder left by a killed
    run while the target was missing is moved back (the old output, whole) by the next write."""
    import hsv_casadi.core.output_folder as of
    monkeypatch.setattr(of, "_exchange", lambda a, b: False)
    out = tmp_path / "out"
    for text in ("old", "new"):
        stage = of.open_output(out, command="test")
        (stage.path / "a.txt").write_text(text)
        stage.commit()
    assert (out / "a.txt").read_text() == "new" and not stages(tmp_path)
    aside = tmp_path / of.stage_name(out, pid=_dead_pid(), tag=of.ASIDE_TAG)
    os.rename(out, aside)  # killed between the two renames
    assert of.clean_stale_stages(out.resolve()) == [] and (out / "a.txt").read_text() == "new"
    assert not stages(tmp_path)


def test_the_working_folder_is_never_moved_away(previous_run, capsys, monkeypatch):
    """``--out .`` inside an earlier output: the files are moved in one by one, the folder stays the same."""
    monkeypatch.chdir(previous_run)
    inode = previous_run.stat().st_ino
    assert main([*SIMULATE, "--no-plots", "--out", "."]) == 0
    assert Path.cwd().stat().st_ino == inode == previous_run.stat().st_ino
    assert (previous_run / "notes.txt").read_text() == "kept\n" and not (previous_run / "controls.png").exists()
    assert not stages(previous_run.parent)


def test_an_owned_file_that_cannot_be_read_is_not_replaced(tmp_path, monkeypatch):
    """An owned file whose bytes cannot be read (no read permission for this user) cannot be shown unchanged:
    adding a file of that name to the output is refused and the file is kept, in a folder replacement too."""
    import hsv_casadi.core.output_folder as of
    from hsv_casadi.core.output_file import OutputTargetError
    out = tmp_path / "out"
    stage = of.open_output(out, command="test")
    (stage.path / "a.txt").write_text("first")
    stage.commit()
    of.write_owned_file(out, "a.txt", "second")  # owned and unchanged: replaced, manifest updated
    assert (out / "a.txt").read_text() == "second"
    real = of.sha256_file

    def unreadable(path):
        if Path(path).name == "a.txt":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(of, "sha256_file", unreadable)
    with pytest.raises(OutputTargetError, match="a file hsv did not write"):
        of.write_owned_file(out, "a.txt", "third")
    with pytest.raises(OutputTargetError, match=r"were edited since \(a.txt\)"):
        of.open_output(out, command="test")
    monkeypatch.setattr(of, "sha256_file", real)
    assert (out / "a.txt").read_text() == "second"


def test_an_owned_file_replaced_by_a_link_to_the_same_bytes_is_the_users_not_the_tools(tmp_path):
    """An owned file swapped for a symbolic link to a file with the very same bytes: the link is not the regular
    file the tool wrote, so adding a file of that name, or replacing the output, is refused, and the file the link
    points to is not written through."""
    import hsv_casadi.core.output_folder as of
    from hsv_casadi.core.output_file import OutputTargetError
    out = tmp_path / "out"
    stage = of.open_output(out, command="test")
    (stage.path / "a.txt").write_text("first")
    stage.commit()
    theirs = tmp_path / "theirs.txt"
    theirs.write_text("first")  # the same bytes, so the same SHA-256 as the manifest's
    (out / "a.txt").unlink()
    (out / "a.txt").symlink_to(theirs)
    with pytest.raises(OutputTargetError, match="a file hsv did not write"):
        of.write_owned_file(out, "a.txt", "second")
    with pytest.raises(OutputTargetError, match=r"were edited since \(a.txt\)"):
        of.open_output(out, command="test")
    assert (out / "a.txt").is_symlink() and theirs.read_text() == "first"


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o000])
def test_a_written_file_has_the_mode_open_would_give_it_read_write_for_whom_the_umask_allows(tmp_path, umask):
    """write_file creates its file (through a temporary one) with 0o666 less the umask, as open() and every other
    tool would: data, never executable, group- and world-readable only where the user's umask says so."""
    import os
    import stat

    from hsv_casadi.core.output_file import write_file

    old = os.umask(umask)
    try:
        path = write_file(tmp_path / f"m{umask:o}.txt", "data")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o666 & ~umask and path.read_text() == "data"


def test_a_figure_saved_to_a_path_given_as_text_makes_its_folder_and_is_a_png(tmp_path):
    """save_figure takes a str or a Path: the folder is made, the format follows the suffix, the Path returned."""
    from hsv_casadi.core.figures import save_figure

    fig = matplotlib.figure.Figure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1], [0, 1])
    target = tmp_path / "new" / "folder" / "plot.png"
    written = save_figure(fig, str(target), dpi=50)
    assert written == target and isinstance(written, Path)
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and sorted(p.name for p in target.parent.iterdir()) == ["plot.png"]


def test_a_new_file_on_a_filesystem_without_hard_links_is_renamed_into_place_and_never_replaces(tmp_path, monkeypatch):
    """replace=False where os.link fails (FAT, some network shares): the file arrives by rename after an existence
    check; an existing file is kept and refused; no temporary is left either way."""
    import hsv_casadi.core.output_file as of

    def no_links(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(of.os, "link", no_links)
    target = tmp_path / "result.json"
    of.write_file(target, "first", replace=False)
    assert target.read_text() == "first" and sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]
    with pytest.raises(of.OutputExistsError, match="exists; it is never replaced"):
        of.write_file(target, "second", replace=False)
    assert target.read_text() == "first" and sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]
