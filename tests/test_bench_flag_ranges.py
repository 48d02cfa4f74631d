"""``hsv bench`` count flags: each range end is accepted and one past it is refused (issue 21, drawn mutants).

The ranges are the ones ``cmd_bench`` documents through ``check_count`` (``--repeats`` [1, 20],
``--campaign-runs`` [0, 1000], ``--campaign-workers`` [1, 1024], ``--python-reference-s`` [0, 800],
``--acceptance-rounds`` [0, 20]).  The benchmark itself is replaced by a stub that records what it was
called with, so an accepted value must also reach ``run_benchmark`` unchanged.
"""
import pytest

import hsv_casadi.bench.benchmark as bench
from hsv_casadi.cli import main

RANGES = [("repeats", "repeats", 1, 20), ("campaign-runs", "campaign_runs", 0, 1000),
          ("campaign-workers", "campaign_workers", 1, 1024), ("python-reference-s", "python_reference_s", 0, 800),
          ("acceptance-rounds", "acceptance_rounds", 0, 20)]


@pytest.fixture
def calls(monkeypatch):
    seen = []
    monkeypatch.setattr(bench, "run_benchmark", lambda **kw: seen.append(kw) or {"stub": True})
    monkeypatch.setattr(bench, "print_report", lambda report: None)
    monkeypatch.setattr(bench, "save_report", lambda report, out: out)
    return seen


@pytest.mark.parametrize("flag, key, lo, hi", RANGES)
def test_bench_count_flag_refuses_one_past_each_end(capsys, tmp_path, calls, flag, key, lo, hi):
    for bad in (lo - 1, hi + 1):
        code = main(["bench", f"--{flag}", str(bad), "--out", str(tmp_path / "b.json")])
        err = capsys.readouterr().err
        assert code == 2, (flag, bad)
        value = float(bad) if key == "python_reference_s" else bad  # the one float flag prints as a float
        assert f"--{flag} = {value} is outside the valid range [{lo}, {hi}]" in err, err
    assert calls == []


@pytest.mark.parametrize("flag, key, lo, hi", RANGES)
def test_bench_count_flag_accepts_each_end_and_passes_it_on(capsys, tmp_path, calls, flag, key, lo, hi):
    for good in (lo, hi):
        code = main(["bench", f"--{flag}", str(good), "--out", str(tmp_path / "b.json")])
        capsys.readouterr()
        assert code == 0, (flag, good)
        assert calls[-1][key] == good
    assert len(calls) == 2
