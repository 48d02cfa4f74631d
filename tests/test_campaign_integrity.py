"""hsv montecarlo integrity (issue 13) and the local dask cluster (issue 12): every refusal is one line, exit 2;
failed runs (diverged, invalid record, over a threshold) are counted, listed and give exit 1."""
import io
import json
import math
import shlex
import zipfile

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.core.progress import text_progress
from sims import campaign as mc
from sims import scenarios
from sims.campaign import executors
from sims.closed_loop import SimulationDiverged

TINY = ["--runs", "2", "--seed", "3", "--duration", "2", "--quiet", "--no-plots"]
TINY_SPEC = mc.CampaignSpec(runs=2, seed=3, duration=2.0)


def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hsv montecarlo: error: ") and "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A finished 2-run, 2-s campaign (local, in-process)."""
    out = tmp_path_factory.mktemp("tiny")
    return mc.run_campaign(TINY_SPEC, out, workers=1, progress=False, plots=False)


def _bytes(path):
    with open(path, "rb") as f:
        return f.read()


# ------------------------------------------------------------------------------------------- --load refusals


def test_load_refuses_files_that_are_not_campaign_files(tiny, tmp_path, capsys):
    good = _bytes(tiny.path)
    cases = {"empty.npz": (b"", "the file is empty"),
             "notes.txt": (b"these are my notes\n", "not a zip archive"),
             "truncated.npz": (good[: len(good) // 2], "truncated or damaged zip archive")}
    other = io.BytesIO()
    np.savez(other, t=np.arange(3.0), V=np.ones(3))  # e.g. hsv simulate's histories.npz
    cases["histories.npz"] = (other.getvalue(), "the archive has no meta_json member")
    foreign = io.BytesIO()
    with zipfile.ZipFile(foreign, "w") as zf:
        zf.writestr("readme.txt", "hello")
    cases["foreign.zip"] = (foreign.getvalue(), "the archive has no meta_json member")
    for name, (data, reason) in cases.items():
        f = tmp_path / name
        f.write_bytes(data)
        assert main(["montecarlo", "--load", str(f), "--no-plots"]) == 2, name
        line = _one_error_line(capsys, str(f), reason)
        assert "pickle" not in line.lower()
    assert main(["montecarlo", "--load", str(tmp_path / "missing.npz")]) == 2
    _one_error_line(capsys, "cannot load campaign file", "missing.npz")
    # A pickled object array inside a genuine-looking archive is refused, not unpickled.
    pickled = io.BytesIO()
    np.savez(pickled, meta_json=np.array([{"format": "hsv-montecarlo/1"}], dtype=object))
    (tmp_path / "objects.npz").write_bytes(pickled.getvalue())
    assert main(["montecarlo", "--load", str(tmp_path / "objects.npz"), "--no-plots"]) == 2
    assert "pickle" not in _one_error_line(capsys, "objects.npz", "member meta_json is not a plain array").lower()


# ------------------------------------------------------------------------------------------- flag checks


@pytest.mark.parametrize("flag", ["--max-gamma-error-deg", "--max-V-error-mps"])
@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_thresholds_reject_nan_inf_and_negative_before_any_work(flag, value, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["montecarlo", *TINY, "--out", str(out), flag, value]) == 2
    _one_error_line(capsys, flag, value, "finite number >= 0")
    assert not out.exists()
    with pytest.raises(mc.CampaignError, match="valid range"):
        mc.check_thresholds({"max_abs_V_error_mps": float(value)})


def test_run_count_ceiling_and_its_override(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["montecarlo", "--runs", "1000000000", "--out", str(out)]) == 2
    _one_error_line(capsys, "runs = 1000000000", f"ceiling of {mc.MAX_RUNS}", f"valid range [1, {mc.MAX_RUNS}]",
                    "--allow-large")
    assert not out.exists()
    # With --allow-large the ceiling is passed and the next check (here a bad scheduler) is the one that answers.
    assert main(["montecarlo", "--runs", str(mc.MAX_RUNS + 1), "--allow-large", "--executor", "dask",
                 "--scheduler", "notanaddress", "--out", str(out)]) == 2
    _one_error_line(capsys, "--scheduler 'notanaddress' is not a scheduler address")
    big = mc.CampaignSpec(runs=mc.MAX_RUNS, corners=True)
    with pytest.raises(mc.CampaignError, match="ceiling"):
        mc.check_run_count(big)
    assert mc.check_run_count(big, allow_large=True) == mc.MAX_RUNS + 32


def test_output_folder_is_checked_before_any_work(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("mine\n")
    assert main(["montecarlo", *TINY, "--out", str(blocker / "campaign")]) == 2
    _one_error_line(capsys, "output folder", "is not writable")
    assert blocker.read_text() == "mine\n"


def test_scheduler_address_form_and_connection_time_limit(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    for bad in ("notanaddress", "tcp://host", "http://host:8786", "host:99999"):
        assert main(["montecarlo", *TINY, "--executor", "dask", "--scheduler", bad, "--out", str(tmp_path / "x")]) == 2
        _one_error_line(capsys, repr(bad), "tcp://host:port or host:port")
    assert not (tmp_path / "x").exists()
    for good in ("tcp://10.0.0.5:8786", "scheduler.local:8786", "tcp://[::1]:8786"):
        mc.check_executor("dask", None, good)
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    assert main(["montecarlo", *TINY, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1",
                 "--out", str(tmp_path / "y")]) == 2
    _one_error_line(capsys, "cannot connect to the dask scheduler at tcp://127.0.0.1:1 within 1 s")
    assert list((tmp_path / "y" / "runs").glob("*.json")) == []


# ------------------------------------------------------------------------------------------- exit codes


def test_exit_code_is_0_when_all_pass_and_1_when_a_threshold_fails(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", *TINY, "--out", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["failed"] == 0 and d["ok"] == 2
    assert main(["montecarlo", *TINY, "--out", str(out), "--json", "--max-V-error-mps", "0"]) == 1
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["failed"] == 2 and [f["seed"] for f in d["failing_runs"]] == [3, 4] and cap.err == ""
    assert main(["montecarlo", "--load", str(out / "campaign.npz"), "--no-plots"]) == 1  # the stored result
    assert "failing runs: 2 of 2" in capsys.readouterr().out


def test_exit_code_is_1_when_a_run_diverges(tmp_path, capsys, monkeypatch):
    real = scenarios.uncertainty_realization

    def poisoned(duration, options):  # seed 4's C_L multiplier turns NaN from 1 s on
        t, values = real(duration, options)
        if options.seed == 4 and not options.nominal:
            values = values.copy()
            values[t >= 1.0, 0] = np.nan
        return t, values

    monkeypatch.setattr(scenarios, "uncertainty_realization", poisoned)
    assert main(["montecarlo", *TINY, "--workers", "1", "--out", str(tmp_path / "mc")]) == 1
    out = capsys.readouterr().out
    assert "diverged: 1 of 2" in out and "seed-00004 (seed 4): simulation stopped at t = " in out
    assert "reproduce: hsv simulate --scenario paper-case2 --seed 4 " in out


def test_divergence_time_is_carried_as_a_field_not_parsed(monkeypatch):
    def diverging(scenario, options, progress):
        raise SimulationDiverged("the plant left its envelope", time_s=1.25)

    monkeypatch.setattr(mc.run, "simulate_scenario", diverging)
    rec = mc.run_one(TINY_SPEC, "seed-00003")
    assert (rec["status"], rec["message"], rec["diverged_at_s"]) == ("diverged", "the plant left its envelope", 1.25)
    assert SimulationDiverged("x").time_s is None


# ------------------------------------------------------------------------------------------- invalid records


def _edit_metric(out, rid, edit):
    f = mc.run_path(out, rid)
    doc = json.loads(f.read_text())
    edit(doc["record"]["metrics"][0])
    f.write_text(json.dumps(doc))


@pytest.mark.parametrize("edit, reason", [
    (lambda m: m.update(max_abs_V_error_mps=math.nan), "metric max_abs_V_error_mps of kappa run 1 is nan"),
    (lambda m: m.pop("max_abs_gamma_error_deg"), "metric max_abs_gamma_error_deg of kappa run 1 is missing"),
    (lambda m: m.update(beta_c_max="0.3"), "metric beta_c_max of kappa run 1 is not a number ('0.3')"),
    (lambda m: m.update(saturated_elevator_samples=-4), "saturated_elevator_samples of kappa run 1 is not a count"),
])
def test_invalid_run_record_is_a_failed_run_not_dropped(tiny, tmp_path, capsys, edit, reason):
    for rid in TINY_SPEC.run_ids():
        (tmp_path / "runs").mkdir(exist_ok=True)
        mc.run_path(tmp_path, rid).write_bytes(_bytes(mc.run_path(tiny.path.parent, rid)))
    _edit_metric(tmp_path, "seed-00004", edit)
    again = mc.run_campaign(TINY_SPEC, tmp_path, workers=1, progress=False, plots=False)
    assert again.computed == []  # the record is kept (and counted), not silently recomputed or dropped
    a = again.campaign.aggregates
    assert a["runs"] == 2 and a["ok"] == 1 and a["invalid"] == {"count": 1, "ids": ["seed-00004"]}
    assert a["failed"] == 1 and a["percentiles"]["max_abs_V_error_mps"]["random"]["n"] == 1
    (failing,) = a["failing_runs"]
    assert failing["seed"] == 4 and failing["status"] == "invalid" and reason in failing["reasons"][0]
    assert failing["reproduce"].startswith("hsv simulate --scenario paper-case2 --seed 4 ")
    assert main(["montecarlo", "--load", str(again.path), "--no-plots"]) == 1
    out = capsys.readouterr().out
    assert "invalid run records" in out and "seed-00004 (seed 4): invalid run record: " in out


def test_record_edited_inside_the_campaign_file_shows_as_failed(tiny, tmp_path, capsys):
    with zipfile.ZipFile(tiny.path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    meta = json.loads(bytes(np.load(io.BytesIO(members["meta_json.npy"]))).decode())
    meta["records"][0]["metrics"] = []  # "ok" with no metrics: was dropped from the statistics before
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    members["meta_json.npy"] = buf.getvalue()
    edited = tmp_path / "campaign.npz"
    with zipfile.ZipFile(edited, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data)
    c = mc.load_campaign(edited)
    assert c.records[0]["status"] == "invalid" and c.aggregates["failed"] == 1 and c.n_failed == 1
    assert c.aggregates["failing_runs"][0]["reasons"] == ["invalid run record: it has no metrics"]


# ------------------------------------------------------------------------------------------- executors, progress


def test_local_dask_cluster_from_the_cli_equals_the_local_pool_byte_for_byte(tiny, tmp_path, capsys):
    pytest.importorskip("distributed")
    psutil = pytest.importorskip("psutil")
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    out = tmp_path / "dask"
    assert main(["montecarlo", *TINY, "--executor", "dask", "--workers", "2", "--out", str(out)]) == 0
    assert _bytes(out / "campaign.npz") == _bytes(tiny.path)
    timing = json.loads((out / "timing.json").read_text())
    assert timing["executor"] == "dask" and timing["scheduler"] is None and timing["workers"] == 2
    pids = {int(v["worker"].rsplit(":", 1)[1]) for v in timing["per_run"].values()}
    assert pids and not pids & ({psutil.Process().pid} | before)  # ran in the cluster's processes ...
    alive = {p.pid for p in psutil.Process().children(recursive=True) if p.is_running()
             and p.status() != psutil.STATUS_ZOMBIE}
    assert not pids & alive  # ... which are gone afterwards


def test_progress_bar_counts_runs_with_rate_and_eta_and_stays_quiet_in_logs():
    log = io.StringIO()  # not a terminal: a line every 25 %
    report = text_progress("campaign", stream=log, unit="runs", start=20)
    for done in range(21, 101):
        report(done, 100)
    lines = log.getvalue().splitlines()
    assert len(lines) == 5 and "\r" not in log.getvalue()
    assert [ln.split("] ")[1].split()[1] for ln in lines] == ["21/100", "25/100", "50/100", "75/100", "100/100"]
    assert lines[-1].split("] ")[1].split()[2] == "runs" and "ETA 0:00" in lines[-1] and "runs/s" in lines[-1]


def test_ctrl_c_in_process_stops_at_once_keeps_finished_runs_and_exits_130(tmp_path, capsys, monkeypatch):
    real = mc.run.simulate_scenario

    def interrupted_on_seed_4(scenario, options, progress):
        if options.seed == 4 and not options.nominal:
            raise KeyboardInterrupt
        return real(scenario, options, progress=progress)

    monkeypatch.setattr(mc.run, "simulate_scenario", interrupted_on_seed_4)
    assert main(["montecarlo", *TINY, "--workers", "1", "--out", str(tmp_path)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    command = shlex.join(["hsv", "montecarlo", *TINY, "--workers", "1", "--out", str(tmp_path)])
    assert err == [f"hsv montecarlo: interrupted; 1 of 2 runs saved in {tmp_path / 'runs'}; resume with: {command}"]
    assert sorted(p.name for p in (tmp_path / "runs").glob("*.json")) == ["seed-00003.json"]


def test_executor_results_keeps_a_bounded_window_and_yields_before_submitting_more():
    events = []

    class Recording(executors.InProcessExecutor):
        def submit(self, fn, /, *args, **kwargs):
            events.append(f"submit {args[1]}")
            return super().submit(fn, *args, **kwargs)

    def fn(spec, rid):
        if rid == "seed-00003":
            raise RuntimeError("boom")
        return rid

    ids = [mc.seed_id(i) for i in range(5)]
    results = executors.executor_results(Recording(), fn, None, ids, window=2)
    for r in results:
        events.append(f"got {r}")
        if r == "seed-00002":
            break
    results.close()
    assert events == ["submit seed-00000", "submit seed-00001", "got seed-00000", "got seed-00001",
                      "submit seed-00002", "submit seed-00003", "got seed-00002"]
    with pytest.raises(mc.CampaignError, match="run seed-00003 failed: RuntimeError: boom"):
        list(executors.executor_results(executors.InProcessExecutor(), fn, None, ids, window=1))


def test_run_size_guard_applies_to_campaigns(tmp_path, capsys):
    """A campaign of runs above 2e7 steps each is refused before any run, like hsv simulate (--allow-long)."""
    out = tmp_path / "long"
    assert main(["montecarlo", "--runs", "1", "--duration", "50000", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-long" in err[0]
    assert not out.exists()


def test_the_local_dask_cluster_has_the_workers_asked_for(tiny, tmp_path, monkeypatch):
    """``--workers 1`` is a one-worker cluster, not Dask's default of one per core (2 on the CI machine)."""
    distributed = pytest.importorskip("distributed")
    real, sizes = distributed.LocalCluster, []

    def counted(*args, **kwargs):
        cluster = real(*args, **kwargs)
        sizes.append(len(cluster.workers))
        return cluster

    monkeypatch.setattr(distributed, "LocalCluster", counted)
    out = tmp_path / "dask1"
    assert main(["montecarlo", *TINY, "--executor", "dask", "--workers", "1", "--out", str(out)]) == 0
    assert sizes == [1]
    timing = json.loads((out / "timing.json").read_text())
    assert timing["workers"] == 1 and len({v["worker"] for v in timing["per_run"].values()}) == 1
    assert _bytes(out / "campaign.npz") == _bytes(tiny.path)
