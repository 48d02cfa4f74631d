"""The cache proves where each entry came from: only the user's own folder is read, and an entry is used
only for the very key it was made for (else it is rebuilt, with a note), so a result never depends on it."""
import hashlib
import json
import os
import pickle
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hsv_casadi.cli import main
from hsv_casadi.core import codegen, linalg_memo

SHORT = ["simulate", "--nominal", "--no-plots", "--quiet", "--duration", "0.2"]
NOBODY = 65534


def _env(cache, **extra):
    env = {k: v for k, v in os.environ.items() if k not in ("HSV_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}
    env.update({"HSV_CACHE_DIR": str(cache), **extra})
    return env


def _run(cache, out, *args, **extra_env):
    """``hsv simulate`` (short, nominal) in a fresh process with ``cache`` as its cache folder."""
    return subprocess.run([sys.executable, "-m", "hsv_casadi.cli", *SHORT, *args, "--out", str(out)],
                          env=_env(cache, **extra_env), capture_output=True, text=True, timeout=600)


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k != "wall_time_s"}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _results(out) -> tuple:
    """What a run computed: its metrics (but for the wall times) and its histories, as bytes."""
    metrics = json.dumps(_strip(json.loads((Path(out) / "metrics.json").read_text())), sort_keys=True)
    return metrics, (Path(out) / "histories.npz").read_bytes(), (Path(out) / "uncertainty.csv").read_bytes()


def _notes(stderr: str) -> list:
    return [line for line in stderr.splitlines() if line.startswith("hsv: ")]


#: A compiler in front of gcc that keeps what it compiled (keyed by its command line and the C it reads), so
#: that the property test's many rebuilds cost a copy.  Its output is gcc's, byte for byte.
_CC_MEMO = r'''#!{python}
import hashlib, os, shutil, subprocess, sys
args = sys.argv[1:]
if "-o" not in args:
    os.execvp("gcc", ["gcc", *args])
out = args[args.index("-o") + 1]
h = hashlib.sha256()
for a in args:
    h.update((a if a != out else "OUT").encode() + b"\0")
    if a.endswith(".c"):
        h.update(open(a, "rb").read())
store = os.path.join({store!r}, h.hexdigest())
if not os.path.exists(store):
    res = subprocess.run(["gcc", *[a if a != out else store + ".tmp" for a in args]])
    if res.returncode:
        sys.exit(res.returncode)
    os.replace(store + ".tmp", store)
shutil.copyfile(store, out)
'''


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A cache warmed by two clean runs (dt = 0.001 s and 0.00125 s), their outputs, and the memo compiler."""
    base = tmp_path_factory.mktemp("provenance")
    store = base / "cc-store"
    store.mkdir()
    cc = base / "cc"
    cc.write_text(_CC_MEMO.format(python=sys.executable, store=str(store)))
    cc.chmod(0o755)
    cache = base / "cache"
    outs = {}
    for dt in ("0.001", "0.00125"):
        outs[dt] = base / f"clean-{dt}"
        res = _run(cache, outs[dt], "--dt", dt, CC=str(cc))
        assert res.returncode == 0, res.stderr
    return {"cache": cache, "out": outs, "cc": str(cc), "base": base}


def _copy(warm, dest) -> Path:
    cache = Path(dest) / "cache"
    shutil.copytree(warm["cache"], cache, symlinks=True)
    return cache


def _libraries(cache) -> list:
    return sorted(cache.glob("hsv_closed_loop_chunk-*/*.so"))


def _swap(a: Path, b: Path) -> None:
    data = a.read_bytes()
    a.write_bytes(b.read_bytes())
    b.write_bytes(data)


# ------------------------------------------------------------------ the folder: the user's own, or refused


def test_the_cache_folder_and_the_parents_it_creates_are_private(tmp_path, monkeypatch):
    cache = tmp_path / "a" / "b" / "cache"
    monkeypatch.setenv("HSV_CACHE_DIR", str(cache))
    linalg_memo.expm(np.array([[-0.25, 0.125], [0.0, -0.5]]))
    for folder in (tmp_path / "a", tmp_path / "a" / "b", cache, cache / "linalg"):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700, folder


def _refused_simulate(capsys, tmp_path, dt):
    """``hsv simulate`` in this process (a period of its own, so nothing of it is in memory yet): exit code, stderr."""
    code = main([*SHORT, "--dt", dt, "--out", str(tmp_path / "out")])
    return code, capsys.readouterr().err


def test_a_cache_folder_writable_by_others_is_refused(tmp_path, monkeypatch, capsys):
    cache = tmp_path / "shared"
    cache.mkdir()
    cache.chmod(0o777)
    monkeypatch.setenv("HSV_CACHE_DIR", str(cache))
    monkeypatch.setattr(codegen, "_LOADED", {})
    code, err = _refused_simulate(capsys, tmp_path, "0.0004")
    lines = err.strip().splitlines()
    assert code == 2 and len([line for line in lines if ": error: " in line]) == 1, err
    assert f"cache folder {cache} is writable by group and others" in lines[-1] and "chmod 700" in lines[-1], err
    assert list(cache.iterdir()) == [] and not (tmp_path / "out").exists()


@pytest.mark.skipif(os.getuid() != 0, reason="chown to another user needs root")
@pytest.mark.parametrize("which", ["cache", "objects"])
def test_a_folder_of_another_user_is_refused_before_anything_is_loaded(tmp_path, monkeypatch, capsys, which):
    cache = tmp_path / "theirs"
    cache.mkdir(mode=0o700)
    marker = tmp_path / "unpickled"
    planted = cache / "objects"
    planted.mkdir(mode=0o700)
    payload = pickle.dumps(_Plant(marker))
    for name in ("controller-l1-0.pickle", "trim-0.pickle"):
        (planted / name).write_bytes(b"hsv-build-memo 1 " + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    owned = cache if which == "cache" else planted
    os.chown(owned, NOBODY, NOBODY)
    monkeypatch.setenv("HSV_CACHE_DIR", str(cache))
    monkeypatch.setattr(codegen, "_LOADED", {})
    code, err = _refused_simulate(capsys, tmp_path, "0.0005")
    assert code == 2 and f"{owned} is owned by uid {NOBODY}" in err and len(err.strip().splitlines()) <= 2, err
    assert not marker.exists()


@pytest.mark.skipif(os.getuid() != 0, reason="a link of another user needs root")
def test_a_cache_folder_reached_through_another_users_link_is_refused(tmp_path, monkeypatch, capsys):
    mine = tmp_path / "mine"
    mine.mkdir(mode=0o700)
    link = tmp_path / "link"
    link.symlink_to(mine)
    os.lchown(link, NOBODY, NOBODY)  # whoever owns the link can point it anywhere
    monkeypatch.setenv("HSV_CACHE_DIR", str(link))
    monkeypatch.setattr(codegen, "_LOADED", {})
    code, err = _refused_simulate(capsys, tmp_path, "0.000625")
    assert code == 2 and f"cache folder {link} is a link owned by uid {NOBODY}" in err, err
    assert list(mine.iterdir()) == []


# ------------------------------------------------------------------ an entry answers its own key, or is rebuilt


class _Plant:
    """Unpickling it creates ``marker`` (what a planted pickle could do with any command)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def test_a_pickle_whose_header_names_another_key_is_not_unpickled(warm, tmp_path):
    cache = _copy(warm, tmp_path)
    marker = tmp_path / "unpickled"
    victims = sorted((cache / "objects").glob("controller-l1-*.pickle"))
    assert len(victims) == 2
    (donor,) = (cache / "objects").glob("trim-*.pickle")
    head, _, payload = donor.read_bytes().partition(b"\n")
    evil = pickle.dumps(_Plant(marker))
    # The donor's header, valid in every field but its key, with the planted payload's checksum.
    forged = head.replace(hashlib.sha256(payload).hexdigest().encode(), hashlib.sha256(evil).hexdigest().encode())
    assert forged != head
    for entry in victims:
        entry.write_bytes(forged + b"\n" + evil)
    res = _run(cache, tmp_path / "out", "--dt", "0.001", CC=warm["cc"])
    assert not marker.exists(), "a planted pickle was unpickled"
    assert res.returncode == 0, res.stderr
    assert _results(tmp_path / "out") == _results(warm["out"]["0.001"])
    assert _notes(res.stderr), res.stderr  # said what it rebuilt


@pytest.mark.parametrize("what", ["libraries", "index", "controllers", "linalg"])
def test_entries_swapped_between_keys_are_rebuilt_and_give_the_clean_results(warm, tmp_path, what):
    cache = _copy(warm, tmp_path)
    if what == "libraries":  # each library with its sidecars moved to the other key's folder
        a, b = _libraries(cache)
        for sa, sb in zip(sorted(a.parent.glob(a.name + "*")), sorted(b.parent.glob(b.name + "*"))):
            _swap(sa, sb)
    elif what == "index":  # the dt = 0.001 key pointed at the dt = 0.00125 library and back
        _swap(*sorted((cache / "keys").glob("hsv_closed_loop_chunk-*")))
    elif what == "controllers":  # one controller's pickle copied over the other's
        a, b = sorted((cache / "objects").glob("controller-l1-*.pickle"))
        _swap(a, b)
    else:  # two SciPy results of the same size swapped, read as the controllers are built again
        shutil.rmtree(cache / "objects")
        by_size = {}
        for p in sorted((cache / "linalg").iterdir()):
            by_size.setdefault(p.stat().st_size, []).append(p)
        pair = next(v for v in by_size.values() if len(v) >= 2)
        _swap(pair[0], pair[1])
    notes = []
    for dt in ("0.001", "0.00125"):
        out = tmp_path / f"out-{dt}"
        res = _run(cache, out, "--dt", dt, CC=warm["cc"])
        assert res.returncode == 0, res.stderr
        assert _results(out) == _results(warm["out"][dt]), f"dt = {dt}: another run's numbers"
        notes += _notes(res.stderr)
    assert notes and all("rebuilding" in n or "recomputing" in n for n in notes), notes
    again = _run(cache, tmp_path / "again", "--dt", "0.001", CC=warm["cc"])  # repaired: quiet and warm
    assert again.returncode == 0 and _notes(again.stderr) == [], again.stderr


def _foreign_library(where: Path) -> bytes:
    src = where / "foreign.c"
    src.write_text("int hsv_foreign(void) { return 42; }\n")
    subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(where / "foreign.so")], check=True)
    return (where / "foreign.so").read_bytes()


def test_a_foreign_library_with_a_matching_checksum_is_rebuilt_once(warm, tmp_path):
    cache = _copy(warm, tmp_path)
    foreign = _foreign_library(tmp_path)
    for lib in _libraries(cache):
        lib.write_bytes(foreign)
        (lib.parent / (lib.name + ".sha256")).write_text(f"{hashlib.sha256(foreign).hexdigest()} {len(foreign)}\n")
    res = _run(cache, tmp_path / "out", "--dt", "0.001", CC=warm["cc"])
    assert res.returncode == 0, res.stderr
    assert _results(tmp_path / "out") == _results(warm["out"]["0.001"])
    notes = _notes(res.stderr)
    assert len(notes) == 1 and "rebuilding it" in notes[0], res.stderr
    again = _run(cache, tmp_path / "again", "--dt", "0.001", CC=warm["cc"])
    assert again.returncode == 0 and _notes(again.stderr) == [], again.stderr


def test_cold_and_warm_caches_give_the_same_bytes(warm, tmp_path):
    res = _run(tmp_path / "cold", tmp_path / "out", "--dt", "0.001", CC=warm["cc"])
    assert res.returncode == 0, res.stderr
    assert _results(tmp_path / "out") == _results(warm["out"]["0.001"])
    res = _run(warm["cache"], tmp_path / "warm", "--dt", "0.001", CC=warm["cc"])
    assert res.returncode == 0 and _results(tmp_path / "warm") == _results(warm["out"]["0.001"])


# ------------------------------------------------------------------ any damage: the clean numbers, or one line


def _kinds(cache: Path) -> dict:
    """The cache's entries by kind (a library moves with its sidecars: one entry)."""
    return {"libraries": [sorted(p.parent.glob(p.name + "*")) for p in _libraries(cache)],
            "index": [[p] for p in sorted((cache / "keys").iterdir())],
            "linalg": [[p] for p in sorted((cache / "linalg").iterdir())],
            "objects": [[p] for p in sorted((cache / "objects").iterdir())]}


_ACTION = st.tuples(st.sampled_from(["keep", "permute", "truncate", "foreign"]), st.randoms(use_true_random=False),
                    st.floats(0.0, 1.0))


@settings(max_examples=15)
@given(damage=st.fixed_dictionaries({kind: _ACTION for kind in ("libraries", "index", "linalg", "objects")}))
def test_any_damage_gives_the_clean_numbers_or_one_line(warm, damage):
    """Entries of each kind permuted among their keys, truncated or replaced by a foreign library (with a
    checksum that agrees): the clean run's numbers (exit 0), or one line and exit 2; never other numbers."""
    clean = _results(warm["out"]["0.001"])
    with tempfile.TemporaryDirectory(dir=warm["base"]) as tmp:
        tmp = Path(tmp)
        cache = _copy(warm, tmp)
        foreign = _foreign_library(tmp)
        for kind, entries in _kinds(cache).items():
            how, rng, fraction = damage[kind]
            if how == "permute":
                contents = [[f.read_bytes() for f in files] for files in entries]
                order = list(range(len(entries)))
                rng.shuffle(order)
                for files, k in zip(entries, order):
                    for f, data in zip(files, contents[k]):
                        f.write_bytes(data)
            elif how == "truncate":
                for files in entries:
                    f = rng.choice(files)
                    f.write_bytes(f.read_bytes()[: int(fraction * f.stat().st_size)])
            elif how == "foreign":
                for files in entries:
                    f = rng.choice(files)
                    f.write_bytes(foreign)
                    sidecar = f.parent / (f.name + ".sha256")
                    if sidecar.exists():  # a library, with a checksum that agrees
                        sidecar.write_text(f"{hashlib.sha256(foreign).hexdigest()} {len(foreign)}\n")
        res = _run(cache, tmp / "out", "--dt", "0.001", CC=warm["cc"])
        assert res.returncode in (0, 2), res.stderr
        if res.returncode == 0:
            assert _results(tmp / "out") == clean, f"exit 0 with other numbers after {damage}"
        else:
            errors = [line for line in res.stderr.splitlines() if ": error: " in line]
            assert len(errors) == 1, res.stderr
