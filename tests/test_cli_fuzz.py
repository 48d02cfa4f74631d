"""Random command lines for every subcommand, built from the parser's own flags (issue 13).

Each example runs in-process through ``hsv_casadi.cli.main(argv)`` in a fresh folder and must end
with exit code 0, 1 or 2, no traceback, no warning, at most one error line (exactly one for exit 2),
and nothing changed outside that folder.  The cheap commands (trim, linearize, l1-check, trim-map
on grids of at most 3 x 3) run for real; for the long ones (simulate, compare-allocation, bench,
export-c, montecarlo) the long computation is replaced by a sentinel, so what is fuzzed is
everything before it: parsing, validation, size ceilings and output-location checks.
"""
import argparse
import contextlib
import importlib
import inspect
import io
import os
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from hsv_casadi.cli import build_parser, main
from hsv_casadi.core.params import AeroCoefficients, VehicleParams, field_names

REPO = Path(__file__).resolve().parents[1]


class ReachedWork(BaseException):
    """Raised by the stubs: the command accepted its input and started the long computation."""


def _reached(*args, **kwargs):
    raise ReachedWork


def _stubs() -> list[tuple[object, str]]:
    """(namespace, name) of every long computation the fuzz must not run."""
    mc = build_parser()._subparsers._group_actions[0].choices["montecarlo"].get_default("func")
    assert "mc.run_campaign(" in inspect.getsource(mc), "update the fuzz stubs: cmd_montecarlo no longer calls run_campaign"
    return [(importlib.import_module("sims.scenarios"), "simulate_scenario"),
            (importlib.import_module("sims.compare_allocation"), "run_comparison"),
            (importlib.import_module("hsv_casadi.bench.benchmark"), "run_benchmark"),
            (importlib.import_module("hsv_casadi.export"), "export_c"),
            (importlib.import_module("hsv_casadi.export.fmu"), "export_fmus"),
            (importlib.import_module("sims.campaign"), "run_campaign"),
            (importlib.import_module("hsv_casadi.control.loop_analysis"), "sampled_loop")]


NUMBERS = st.one_of(
    st.sampled_from(["0", "-0", "1", "-1", "0.5", "2", "nan", "-nan", "inf", "-inf", "1e308", "-1e308", "1e-300",
                     "5e-324", "1e9", "4590.28", "33528", "7.3152", "abc", "", "1,5", "0x10"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr))
INTS = st.sampled_from(["0", "-1", "1", "2", "3", "5", "31", "32", "-5", "1.5", "x", "", "99999999999999999999"])
#: trim-map grids that either run in well under a second (<= 3 x 3) or are refused by a guard.
GRID = st.sampled_from(["-1", "0", "1", "2", "3", "100000", "x"])
#: montecarlo run counts kept small: the run-count ceiling is part of the montecarlo work, not fuzzed here.
RUNS = st.sampled_from(["-1", "0", "1", "2", "x"])
TEXT = st.sampled_from(["", "x", "a b", "-", "--", "é", "tcp://", "notanaddress", "1"])
PATHS = st.sampled_from(["out", "a_file", "a_file/sub", "missing/deep/x", "ro_dir", "ro_dir/x.json", "dir_exists",
                         "x.npz", "x.mat", "x.json", "x.txt", "/proc/x", "/proc/x.json", "", "dir_exists/",
                         # spellings: blanks, dots, the root, a NUL, a name too long, links of every kind
                         " ", ".", "..", "./", "/", "//", "~", "dir_exists/../a_file", "a\x00b", "n" * 300,
                         "x" * 300 + "/y", "out\n", "link_loop", "link_loop/x", "dangling", "dangling/x",
                         "link_to_dir", "link_to_dir/x", "link_to_file", "link_to_file.json"])
SET_NAMES = st.sampled_from(field_names(VehicleParams) + field_names(AeroCoefficients) + ["wingspan", "", "mass ", "MASS"])
#: Study files each example's folder holds (written by the test), shipped names and non-files.
STUDY_FILES = {"good.toml": '[scenario]\nduration = 1.0\n[vehicle]\nnozzle_arm = 20.0\n',
               "typo.toml": "[vehicle]\nmas = 1.0\n", "range.toml": "[aero]\nlift_alpha = -1.0\n",
               "type.toml": '[simulation]\nsubsteps = "two"\n', "notoml.toml": "mass = = 1\n",
               "section.toml": "[spec]\nruns = 1\n", "binary.toml": "\udcff"}
STUDIES = st.sampled_from(sorted(STUDY_FILES) + ["paper-case1", "paper-case2", "paper-case9", "missing.toml",
                                                 "a_file", "dir_exists", "", "-"])
#: The per-user cache as the environment gives it: unset (the sandbox's), empty, relative, a file, a
#: folder open to everyone (refused), a folder it cannot create, a path with a link loop.
CACHE_DIRS = st.sampled_from([None, None, "", "rel-cache", "a_file", "a_file/c", "open_dir", "/proc/c",
                              "link_loop/c", "dir_exists"])
SET_PAIRS = st.one_of(st.builds(lambda n, v: f"{n}={v}", SET_NAMES, NUMBERS), st.sampled_from(["mass", "=", "=1"]))


def _value_strategy(command: str, action: argparse.Action):
    """A strategy for the tokens following ``action``'s flag."""
    if action.nargs == 0:
        return st.just([])
    if command == "trim-map" and action.dest in ("nV", "nh"):
        one = GRID
    elif command == "montecarlo" and action.dest == "runs":
        one = RUNS
    elif action.dest == "set":
        one = SET_PAIRS
    elif action.dest in ("out", "load"):
        one = PATHS
    elif action.dest in ("study", "scenario", "source"):
        one = STUDIES
    elif action.choices:
        one = st.sampled_from(list(action.choices) + ["bogus"])
    elif action.type is float:
        one = NUMBERS
    elif action.type is int:
        one = INTS
    else:
        one = TEXT
    if action.default not in (None, False, []) and not isinstance(action.default, (list, bool)):
        one = st.one_of(st.just(str(action.default)), one)  # often the default: reach deeper than the first check
    n = action.nargs if isinstance(action.nargs, int) else 1
    return st.lists(one, min_size=n, max_size=n)


def _flags(command: str, sub: argparse.ArgumentParser) -> list[tuple[str, argparse.Action]]:
    return [(a.option_strings[-1], a) for a in sub._actions if a.option_strings and a.dest != "help"]


PARSER = build_parser()
SUBCOMMANDS = PARSER._subparsers._group_actions[0].choices


@st.composite
def command_lines(draw):
    command = draw(st.sampled_from(sorted(SUBCOMMANDS)))
    flags = _flags(command, SUBCOMMANDS[command])
    argv = ["--debug"] if draw(st.booleans()) and draw(st.booleans()) else []
    argv.append(command)
    chosen = draw(st.lists(st.sampled_from(flags), max_size=4)) if flags else []
    chosen += [f for f in flags if f[1].dest == "set" and draw(st.booleans())]  # vehicle overrides, often
    if command == "trim-map":  # keep every real trim map small (the guard refuses the huge ones)
        chosen += [f for f in flags if f[1].dest in ("nV", "nh", "quiet")]
    for flag, action in chosen:
        argv.append(flag)
        argv += draw(_value_strategy(command, action))
    if draw(st.integers(0, 9)) == 0:
        argv.append(draw(st.sampled_from(["--nonsense", "extra", "-x", "--V=1"])))
    return argv, draw(CACHE_DIRS)


def _tracked_mtimes() -> dict:
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True).stdout.split()
    return {f: os.stat(REPO / f).st_mtime_ns for f in files if (REPO / f).exists()}


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    base = tmp_path_factory.mktemp("fuzz")
    with pytest.MonkeyPatch.context() as mp:
        for namespace, name in _stubs():
            if isinstance(namespace, dict):
                mp.setitem(namespace, name, _reached)
            else:
                mp.setattr(namespace, name, _reached)
        # The per-user cache lives elsewhere (a command that reaches its work may memoize its trim there).
        mp.setenv("HSV_CACHE_DIR", str(tmp_path_factory.mktemp("fuzz-cache")))
        mp.setattr(tempfile, "tempdir", str(base / "tmp"))
        (base / "tmp").mkdir()
        mp.chdir(base)
        yield base, _tracked_mtimes()


@settings(max_examples=250, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(example=command_lines())
# Cases a second reading found (each once exit 3): always run, whatever the draw.
@example(example=(["montecarlo", "--runs", "1", "--out", "n" * 300], None))
@example(example=(["montecarlo", "--load", "n" * 300], None))
@example(example=(["simulate", "--no-plots", "--out", "out"], "dir_exists"))
@example(example=(["simulate", "--no-plots", "--out", "a\x00b"], None))
def test_random_command_lines_fail_cleanly(sandbox, example):
    argv, cache_dir = example
    base, repo_before = sandbox
    work = Path(tempfile.mkdtemp(prefix="ex-", dir=base))
    (work / "a_file").write_text("mine")
    (work / "dir_exists").mkdir()
    (work / "ro_dir").mkdir(mode=0o555)
    (work / "open_dir").mkdir()
    os.chmod(work / "open_dir", 0o777)
    os.symlink("link_loop", work / "link_loop")
    os.symlink("nowhere", work / "dangling")
    os.symlink("dir_exists", work / "link_to_dir")
    os.symlink("a_file", work / "link_to_file")
    os.symlink("a_file", work / "link_to_file.json")
    for name, text in STUDY_FILES.items():
        (work / name).write_bytes(text.encode("utf-8", "surrogateescape"))
    os.chdir(work)
    before = sorted(p.name for p in base.iterdir())
    out, err = io.StringIO(), io.StringIO()
    cache_before = os.environ["HSV_CACHE_DIR"]
    if cache_dir is not None:
        os.environ["HSV_CACHE_DIR"] = cache_dir
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except ReachedWork:
                code = "reached work"
    finally:
        os.environ["HSV_CACHE_DIR"] = cache_before
        os.chdir(base)
    text = err.getvalue()
    event(f"{next(a for a in argv if a != '--debug')}: exit {code}")
    argv = [*argv, f"(HSV_CACHE_DIR={cache_dir!r})"]  # in the failure messages  # --hypothesis-show-statistics
    code = 0 if code == "reached work" else code
    assert code in (0, 1, 2), f"{argv}: exit {code}\n{text}"
    assert "Traceback" not in text and "internal error" not in text and "Warning" not in text, f"{argv}\n{text}"
    errors = [line for line in text.splitlines() if ": error:" in line]
    assert len(errors) <= 1, f"{argv}\n{text}"
    if code == 2:  # bad input: that one line and nothing else
        assert len(errors) == 1 and len(text.splitlines()) == 1, f"{argv}\n{text}"
    assert (work / "a_file").read_text() == "mine", argv
    assert os.readlink(work / "link_to_dir") == "dir_exists", argv
    named = [*argv, cache_dir or ""]
    if not any(a.startswith("dir_exists") for a in named):  # written only when named itself, never through the link
        assert not list((work / "dir_exists").iterdir()), argv
    assert sorted(p.name for p in base.iterdir()) == before, f"{argv} wrote next to its folder"
    assert not list((base / "tmp").iterdir()), f"{argv} left an error report in the temp folder"
    assert _tracked_mtimes() == repo_before, f"{argv} changed a file of the repository"
