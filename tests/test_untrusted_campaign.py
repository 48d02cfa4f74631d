"""Campaign files are data: printed strings are sanitized, declared sizes are checked before allocating,
an envelope without a finite sample says so."""
import io
import json
import time
import zipfile

import numpy as np
import pytest

from hsv_casadi.cli import main
from sims import campaign as mc

from .test_campaign_integrity import TINY_SPEC


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return mc.run_campaign(TINY_SPEC, tmp_path_factory.mktemp("tiny"), workers=1, progress=False, plots=False)


def _members(path):
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _meta(members):
    return json.loads(bytes(np.load(io.BytesIO(members["meta_json.npy"]))).decode())


def _write(path, members, meta=None, **arrays):
    if meta is not None:
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        members = {**members, "meta_json.npy": buf.getvalue()}
    for name, value in arrays.items():
        buf = io.BytesIO()
        np.lib.format.write_array(buf, value)
        members[f"{name}.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for n, data in members.items():
            zf.writestr(n, data)
    return path


def test_terminal_escapes_in_a_campaign_file_are_printed_as_text(tiny, tmp_path, capsys):
    members = _members(tiny.path)
    meta = _meta(members)
    for r in meta["records"]:
        r["reproduce"] += " \x1b]0;owned\x07\x1b[2J\x9b"
    path = _write(tmp_path / "campaign.npz", members, meta)
    assert main(["montecarlo", "--load", str(path), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\x9b" not in out
    assert "\\x1b]0;owned\\x07\\x1b[2J\\x9b" in out  # shown, as text


def test_a_declared_run_count_is_checked_against_the_file_before_anything_is_allocated(tiny, tmp_path, capsys):
    members = _members(tiny.path)
    meta = _meta(members)
    meta["spec"]["runs"] = 100_000_000  # a 30-kB file declaring 1e8 runs
    path = _write(tmp_path / "campaign.npz", members, meta)
    start = time.perf_counter()
    assert main(["montecarlo", "--load", str(path), "--no-plots"]) == 2
    assert time.perf_counter() - start < 5.0  # refused from the counts, not after listing 1e8 run ids
    err = capsys.readouterr().err
    assert "declares 100000000 runs, it holds 2" in err and len(err.splitlines()) == 1


def test_an_envelope_member_larger_than_its_runs_allow_is_refused_unread(tiny, tmp_path, capsys):
    members = _members(tiny.path)
    huge = np.zeros((2, 200_001))  # more windows than the longest accepted run has
    path = _write(tmp_path / "campaign.npz", members, abs_V_error_mps=huge)
    assert main(["montecarlo", "--load", str(path), "--no-plots"]) == 2
    assert "member abs_V_error_mps declares" in capsys.readouterr().err


def test_an_envelope_without_a_finite_sample_says_so(tiny, tmp_path, capsys):
    members = _members(tiny.path)
    nan = np.full(np.load(io.BytesIO(members["abs_gamma_error_deg.npy"])).shape, np.nan)
    path = _write(tmp_path / "campaign.npz", members, abs_gamma_error_deg=nan, abs_V_error_mps=nan)
    out = tmp_path / "figs"
    assert main(["montecarlo", "--load", str(path), "--out", str(out)]) == 0  # the tiny campaign passes (was: in (0, 1))
    assert "envelope: no finite sample in any run" in capsys.readouterr().out
    assert (out / "envelope.png").exists()
