"""Monte Carlo campaign (sims/campaign/, hsv_casadi/cli/montecarlo.py): executors agree byte for byte, resume, divergence, aggregates, CLI."""
import argparse
import dataclasses
import inspect
import json
import os
import pickle
import shlex
import sys
import time
import zipfile

import numpy as np
import pytest

from hsv_casadi.cli import montecarlo as cli_montecarlo
from hsv_casadi.cli import build_parser, main
from sims import campaign as mc
from sims import scenarios
from sims.scenarios import simulate_scenario

# 4 random realizations + the 32 corners, 30 s each: every executor test compares against this campaign.
REF = mc.CampaignSpec(runs=4, seed=1, corners=True, duration=30.0)
# Seeds 4..6, 20 s; the divergence test poisons seed 5's uncertainty with NaN from 12.5 s on.
DIVERGING = mc.CampaignSpec(runs=3, seed=4, duration=20.0)


def _bytes(path):
    with open(path, "rb") as f:
        return f.read()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc-ref")
    outcome = mc.run_campaign(REF, out, workers=1, progress=False, plots=False)
    return outcome


# ------------------------------------------------------------------------------------------- pure functions


def test_percentiles_on_known_inputs():
    st = mc.percentiles(np.arange(1.0, 102.0))  # 1..101: linear interpolation hits integers
    assert st == {"n": 101, "p5": 6.0, "p50": 51.0, "p95": 96.0, "max": 101.0}
    st = mc.percentiles([4.0, np.nan, 1.0, 2.0, 3.0])  # NaN (diverged) left out
    assert st["n"] == 4 and st["p50"] == 2.5 and st["max"] == 4.0
    assert st["p5"] == pytest.approx(1.15) and st["p95"] == pytest.approx(3.85)
    assert mc.percentiles([]) == {"n": 0, "p5": None, "p50": None, "p95": None, "max": None}


def _record(rid, gamma=0.1, V=1.0, sat=(0, 0, 0), fallbacks=None, status="ok"):
    kind, number = mc.parse_run_id(rid)
    m = {"max_abs_gamma_error_deg": gamma, "max_abs_V_error_mps": V, "gamma_error_pct_of_step": gamma / 0.011,
         "rms_gamma_error_deg": gamma / 3, "rms_V_error_mps": V / 3, "delta_e_min_deg": -2 * gamma,
         "delta_e_max_deg": gamma, "phi_min_deg": -V, "phi_max_deg": 0.5, "beta_c_max": 0.2 + gamma,
         "saturated_throttle_samples": sat[0], "saturated_elevator_samples": sat[1], "saturated_nozzle_samples": sat[2]}
    if fallbacks is not None:
        m["allocator_fallbacks"] = fallbacks
    diverged = status != "ok"
    return {"id": rid, "kind": kind, "seed": number if kind == "seed" else None,
            "corner": number if kind == "corner" else None, "status": status,
            "message": "simulation stopped at t = 12.5000 s" if diverged else None,
            "diverged_at_s": 12.5 if diverged else None, "metrics": [] if diverged else [m], "reproduce": f"hsv {rid}"}


def test_a_run_with_one_allocator_fallback_counts_as_a_run_with_fallbacks():
    recs = [_record(mc.seed_id(1), fallbacks=1), _record(mc.seed_id(2), fallbacks=0),
            _record(mc.seed_id(3), fallbacks=2), _record(mc.seed_id(4))]
    assert mc.aggregate(recs)["allocator_fallbacks"] == {"runs": 2, "total": 3}


def test_aggregate_counts_groups_saturation_fallbacks_and_thresholds():
    recs = [_record(mc.seed_id(i), gamma=0.01 * i, V=float(i), sat=(3 if i == 2 else 0, 0, 0)) for i in range(1, 6)]
    recs.append(_record(mc.seed_id(6), status="diverged"))
    recs += [_record(mc.corner_id(0), gamma=0.5, V=9.0, sat=(0, 7, 1), fallbacks=4),
             _record(mc.corner_id(1), gamma=0.2, V=2.0, fallbacks=0)]
    a = mc.aggregate(recs, {"max_abs_gamma_error_deg": 0.045})
    g = a["percentiles"]["max_abs_gamma_error_deg"]
    assert g["random"] == mc.percentiles([0.01, 0.02, 0.03, 0.04, 0.05]) and g["corners"]["n"] == 2
    assert g["all"]["n"] == 7 and g["all"]["max"] == 0.5
    assert a["percentiles"]["max_abs_delta_e_deg"]["corners"]["max"] == 1.0  # |delta_e_min| = 2 gamma
    assert a["percentiles"]["max_abs_phi_deg"]["random"]["p50"] == 3.0
    assert (a["runs"], a["random_runs"], a["corner_runs"], a["ok"]) == (8, 6, 2, 7)
    assert a["diverged"] == {"count": 1, "random": 1, "corners": 0}
    assert a["saturation"]["throttle"] == {"runs": 1, "samples": 3}
    assert a["saturation"]["elevator"] == {"runs": 1, "samples": 7} and a["saturation"]["runs_any"] == 2
    assert a["allocator_fallbacks"] == {"runs": 1, "total": 4}
    assert a["worst"]["max_abs_V_error_mps"]["id"] == "corner-00"
    failing = {f["id"]: f for f in a["failing_runs"]}
    assert list(failing) == ["seed-00005", "seed-00006", "corner-00", "corner-01"]  # campaign order
    assert failing["seed-00006"]["status"] == "diverged" and failing["seed-00006"]["seed"] == 6
    assert "max_abs_gamma_error_deg = 0.05 > 0.045" in failing["seed-00005"]["reasons"]
    with pytest.raises(mc.CampaignError, match="unknown threshold"):
        mc.aggregate(recs, {"gamma": 1.0})


def test_run_list_ids_and_reproduce_commands_match_hsv_simulate():
    from hsv_casadi.cli.study_args import study_from_args
    spec = mc.CampaignSpec(runs=3, seed=40, corners=True, duration=25.0, vehicle={"nozzle_arm": 20.0})
    ids = spec.run_ids()
    assert ids[:3] == ["seed-00040", "seed-00041", "seed-00042"] and ids[3] == "corner-00" and ids[-1] == "corner-31"
    assert len(ids) == 35
    assert mc.CampaignSpec(seed=42, runs=1).reproduce_command("seed-00042") == (
        "hsv simulate --scenario paper-case2 --seed 42 --allocator closed-form --controller l1")
    parser = build_parser()
    for rid in ("seed-00042", "corner-07"):
        argv = shlex.split(spec.reproduce_command(rid))
        assert argv[:2] == ["hsv", "simulate"]
        args = parser.parse_args(argv[1:])
        kind, number = mc.parse_run_id(rid)
        opts = spec.options(kind, number)
        assert (args.seed, args.corner) == ((number, None) if kind == "seed" else (None, number))
        assert args.duration == 25.0 and args.set == ["nozzle_arm=20.0"]
        assert (args.allocator, args.controller) == (opts.allocator, opts.controller_kind)
        assert study_from_args(args).options == opts  # the command flies exactly the run's options
    # qp / baseline pass through unchanged (the simulation itself may not support them yet)
    qp = mc.CampaignSpec(runs=1, allocator="qp", controller_kind="baseline")
    assert qp.options("seed", 1).allocator == "qp" and qp.options("seed", 1).controller_kind == "baseline"
    assert "--allocator qp --controller baseline" in qp.reproduce_command("seed-00001")
    assert pickle.loads(pickle.dumps(mc.run_one)) is mc.run_one and pickle.loads(pickle.dumps(spec)) == spec


# ------------------------------------------------------------------------------------------- executors


def test_one_worker_campaign_matches_direct_simulation(reference):
    c = reference.campaign
    assert c.ids == REF.run_ids() and reference.skipped == [] and reference.computed == REF.run_ids()
    assert c.abs_V_error_mps.shape == c.abs_gamma_error_deg.shape == (36, 30)
    assert c.abs_V_error_mps.dtype == np.float32 and np.all(np.isfinite(c.abs_gamma_error_deg))
    np.testing.assert_array_equal(c.t, np.arange(30.0))
    rec = c.records[c.ids.index("seed-00003")]
    direct = simulate_scenario(REF.scenario_object(), REF.options("seed", 3), progress=False)
    expected = {k: v for k, v in direct.metrics[0].items() if k not in ("wall_time_s", "reference_steps")}
    assert rec["status"] == "ok" and rec["metrics"] == [json.loads(json.dumps(expected))]
    h = direct.runs[0].history
    assert c.abs_gamma_error_deg[2, 7] == np.float32((np.abs(h["gamma_error"][140:160]) * (180 / np.pi)).max())
    corner = c.records[c.ids.index("corner-31")]
    assert corner["seed"] is None and corner["corner"] == 31 and corner["corner_multipliers"]["eps_CM_q"] == 1.525
    assert "wall_time_s" not in json.dumps(c.records)


def test_the_campaign_files_metadata_is_canonical_json(reference):
    """meta_json is JSON with its keys sorted at every level: the file's bytes depend on
    what the campaign holds, not on the order a dict was filled in (run files written by another process or
    version, a record's keys in another order)."""
    with np.load(reference.path) as z:
        text = z["meta_json"].tobytes().decode()
    doc = json.loads(text)
    assert text == json.dumps(doc, sort_keys=True)
    assert list(doc) == sorted(doc) and list(doc["records"][0]) == sorted(doc["records"][0])


def test_local_pool_with_two_workers_gives_the_identical_file(reference, tmp_path):
    out = mc.run_campaign(REF, tmp_path, workers=2, progress=False, plots=False)
    assert _bytes(out.path) == _bytes(reference.path)
    timing = json.loads(out.timing_path.read_text())
    assert timing["workers"] == 2 and timing["computed"] == 36
    assert len({v["worker"] for v in timing["per_run"].values()}) == 2  # really two processes


def test_dask_local_cluster_gives_the_identical_file(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    import logging
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as cluster:
        out = mc.run_campaign(REF, tmp_path, executor="dask", scheduler=cluster.scheduler_address, progress=False,
                              plots=False)
    assert _bytes(out.path) == _bytes(reference.path)
    workers = {v["worker"] for v in json.loads(out.timing_path.read_text())["per_run"].values()}
    assert os.getpid() not in {int(w.rsplit(":", 1)[1]) for w in workers}


def test_interrupt_and_resume_gives_the_same_file_without_redoing_runs(reference, tmp_path):
    seen = []

    def stop_after_five(result):
        seen.append(result["id"])
        if len(seen) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        mc.run_campaign(REF, tmp_path, workers=2, progress=False, plots=False, on_result=stop_after_five)
    saved = sorted(p.stem for p in (tmp_path / "runs").glob("*.json"))
    assert saved == sorted(seen) and not (tmp_path / "campaign.npz").exists()
    stamps = {rid: mc.run_path(tmp_path, rid).stat().st_mtime_ns for rid in saved}

    resumed = mc.run_campaign(REF, tmp_path, workers=2, progress=False, plots=False)
    assert resumed.skipped == [r for r in REF.run_ids() if r in saved]
    assert resumed.computed == [r for r in REF.run_ids() if r not in saved]
    assert {rid: mc.run_path(tmp_path, rid).stat().st_mtime_ns for rid in saved} == stamps
    assert _bytes(resumed.path) == _bytes(reference.path)

    # Lost and corrupted run files are redone, and only those.
    mc.run_path(tmp_path, "corner-05").unlink()
    mc.run_path(tmp_path, "seed-00002").write_text('{"format": "hsv-montecarlo-run/1", "rec')  # torn write
    again = mc.run_campaign(REF, tmp_path, workers=1, progress=False, plots=False)
    assert again.computed == ["seed-00002", "corner-05"] and len(again.skipped) == 34
    assert _bytes(again.path) == _bytes(reference.path)
    done = mc.run_campaign(REF, tmp_path, workers=1, progress=False, plots=False)
    assert done.computed == [] and _bytes(done.path) == _bytes(reference.path)


def test_campaign_file_does_not_depend_on_the_clock(reference, tmp_path, monkeypatch, capsys):
    for rid in REF.run_ids():  # same per-run files, rebuilt "a year later"
        (tmp_path / "runs").mkdir(exist_ok=True)
        (tmp_path / "runs" / f"{rid}.json").write_bytes(_bytes(mc.run_path(reference.path.parent, rid)))
    later = time.time() + 3.2e7
    monkeypatch.setattr(time, "time", lambda: later)
    path = mc.build_campaign_file(tmp_path, REF)
    monkeypatch.undo()
    assert _bytes(path) == _bytes(reference.path)
    with zipfile.ZipFile(path) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        assert zf.namelist()[:2] == ["meta_json.npy", "t_s.npy"]

    # A saved run made by other code is reused (timings are not results) but the resume says so.
    f = mc.run_path(tmp_path, "corner-03")
    doc = json.loads(f.read_text())
    doc["timing"]["code"] = "0123456789abcdef"
    f.write_text(json.dumps(doc))
    capsys.readouterr()
    again = mc.run_campaign(REF, tmp_path, workers=1, progress=False, plots=False)
    assert again.computed == [] and _bytes(again.path) == _bytes(reference.path)
    assert "1 saved runs (e.g. corner-03) were made by different code" in capsys.readouterr().err


def test_divergent_run_is_reported_with_its_seed_and_a_working_reproduce_command(tmp_path, capsys, monkeypatch):
    # Poison the Table 1 realization of seed 5 (NaN C_L multiplier from 12.5 s on): the closed loop itself
    # detects it.  Monkeypatching does not reach worker processes, hence one worker (in-process).
    real = scenarios.uncertainty_realization

    def poisoned(duration, options):
        t, values = real(duration, options)
        if options.seed == 5 and options.uncertainty_corner is None and not options.nominal:
            values = values.copy()
            values[t >= 12.5, 0] = np.nan
        return t, values

    monkeypatch.setattr(scenarios, "uncertainty_realization", poisoned)
    out = mc.run_campaign(DIVERGING, tmp_path / "mc", workers=1, progress=False, plots=False)
    recs = {r["id"]: r for r in out.campaign.records}
    assert [recs[r]["status"] for r in ("seed-00004", "seed-00005", "seed-00006")] == ["ok", "diverged", "ok"]
    bad = recs["seed-00005"]
    assert "simulation stopped at t = 12.4" in bad["message"] and 12.3 < bad["diverged_at_s"] <= 12.5
    a = out.campaign.aggregates
    assert a["diverged"] == {"count": 1, "random": 1, "corners": 0}
    assert a["percentiles"]["max_abs_gamma_error_deg"]["random"]["n"] == 2  # the diverged run is left out
    assert [f["id"] for f in a["failing_runs"]] == ["seed-00005"]
    failing = a["failing_runs"][0]
    assert failing["seed"] == 5 and failing["status"] == "diverged" and failing["reasons"] == [bad["message"]]
    assert failing["reproduce"] == ("hsv simulate --scenario paper-case2 --seed 5 --allocator closed-form "
                                    "--controller l1 --duration 20.0")
    assert np.all(np.isnan(out.campaign.abs_V_error_mps[1, 13:]))  # nothing simulated after the divergence
    assert "seed-00005 (seed 5)" in mc.format_summary(out.campaign)

    # The reproduce command, run through the hsv CLI, hits the same divergence at the same time and place ...
    capsys.readouterr()
    argv = shlex.split(failing["reproduce"])[1:] + ["--quiet", "--no-plots", "--out", str(tmp_path / "repro")]
    main(argv)
    cap = capsys.readouterr()
    assert bad["message"] in cap.out + cap.err
    # ... and reproduces a good run's metrics exactly.
    argv = shlex.split(recs["seed-00004"]["reproduce"])[1:] + ["--quiet", "--no-plots", "--json", "--out",
                                                               str(tmp_path / "repro")]
    assert main(argv) == 0
    metrics = json.loads(capsys.readouterr().out)["runs"][0]
    metrics.pop("wall_time_s")
    metrics.pop("reference_steps")  # in the run's own metrics.json only: campaign records keep their format
    assert recs["seed-00004"]["metrics"] == [metrics]


# ------------------------------------------------------------------------------------------- CLI, figures


def _cli(argv):
    parser = argparse.ArgumentParser(prog="hsv")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_montecarlo.add_montecarlo_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_runs_a_campaign_with_progress_summary_and_json(tmp_path, capsys):
    out = tmp_path / "cli"
    code = _cli(["montecarlo", "--runs", "2", "--seed", "3", "--duration", "20", "--workers", "1", "--out", str(out),
                 "--max-gamma-error-deg", "0.001"])
    cap = capsys.readouterr()
    assert code == 1 and "2/2 runs" in cap.err and "ETA" in cap.err  # exit 1: the campaign ran, runs failed
    assert "max |γ−γ_r| [deg]" in cap.out and "failing runs: 2" in cap.out and "--seed 4" in cap.out
    for f in ("campaign.npz", "timing.json", "envelope.png", "error_histograms.png", "runs/seed-00003.json"):
        assert (out / f).stat().st_size > 0
    code = _cli(["montecarlo", "--runs", "2", "--seed", "3", "--duration", "20", "--out", str(out), "--json",
                 "--quiet", "--no-plots", "--max-gamma-error-deg", "0.001"])
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert code == 1 and cap.err == "" and d["runs"] == 2 and d["thresholds"] == {"max_abs_gamma_error_deg": 0.001}
    assert d == {**mc.load_campaign(out / "campaign.npz").aggregates, "files": d["files"]}


def test_load_round_trip_redraws_the_figures(reference, tmp_path, capsys):
    loaded = mc.load_campaign(reference.path)
    assert loaded.records == reference.campaign.records and loaded.spec == REF
    np.testing.assert_array_equal(loaded.abs_gamma_error_deg, reference.campaign.abs_gamma_error_deg)
    assert _cli(["montecarlo", "--load", str(reference.path), "--out", str(tmp_path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in d.items() if k != "files"} == loaded.aggregates
    assert set(d["files"]) == {"campaign", "envelope_png", "error_histograms_png"}
    for f in ("envelope.png", "error_histograms.png"):
        assert (tmp_path / f).stat().st_size > 10_000

    figs = mc.campaign_figures(loaded)
    ax_V, ax_g = figs["envelope"].axes
    assert ax_V.get_ylabel() == "$|V - V_r|$ [m/s]" and ax_g.get_ylabel() == r"$|\gamma - \gamma_r|$ [deg]"
    assert ax_g.get_xlabel() == "time [s]"
    labels = [t.get_text() for t in ax_V.get_legend().get_texts()]
    assert labels == ["random realizations: 5–95 % (4 runs)", "random realizations: median",
                      "Table 1 corners: 5–95 % (32 runs)", "Table 1 corners: median"]
    median_corners = ax_g.get_lines()[1].get_ydata()[:-1]
    np.testing.assert_allclose(median_corners, np.median(loaded.abs_gamma_error_deg[loaded.is_corner], axis=0),
                               rtol=1e-6)
    hist = figs["error_histograms"].axes
    assert [a.get_xlabel() for a in hist] == [r"max $|\gamma - \gamma_r|$ [deg]", "max $|V - V_r|$ [m/s]"]
    # the paper's 3.5 % of the largest gamma step (1.1 deg in paper-case2): 0.0385 deg
    (claim,) = [ln for ln in ax_g.get_lines() if ln.get_label().startswith("paper: 3.5 %")]
    assert claim.get_ydata()[0] == pytest.approx(0.035 * 1.1)
    assert [t.get_text() for t in hist[0].get_legend().get_texts()] == ["random realizations (4)",
                                                                        "Table 1 corners (32)"]
    assert sum(p.get_height() for p in hist[0].patches) == 36


def test_errors_are_clear(tmp_path, reference, monkeypatch):
    with pytest.raises(mc.CampaignError, match="unknown scenario 'paper-case9'; valid names: envelope-sweep, paper-case1, paper-case2"):
        mc.CampaignSpec(scenario="paper-case9")
    with pytest.raises(mc.CampaignError, match="campaign is empty"):
        mc.CampaignSpec(runs=0)
    with pytest.raises(mc.CampaignError, match="unknown vehicle parameter"):
        mc.CampaignSpec(vehicle={"wingspan": 3.0})
    with pytest.raises(mc.CampaignError, match="allocator must be"):
        mc.CampaignSpec(allocator="lp")
    with pytest.raises(mc.CampaignError, match="is not a scheduler address"):  # no address: a LocalCluster
        mc.run_campaign(REF, tmp_path, executor="dask", scheduler="notanaddress")
    with pytest.raises(mc.CampaignError, match="bad run id"):
        mc.parse_run_id("corner-32")
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "distributed", None)  # as if not installed
        with pytest.raises(mc.CampaignError, match="needs the 'distributed' package: pip install distributed"):
            mc.run_campaign(mc.CampaignSpec(runs=1, duration=1.0), tmp_path, executor="dask",
                            scheduler="tcp://127.0.0.1:1", progress=False)
    # Run files of another campaign in the same folder are refused, not mixed in or overwritten.
    other = mc.CampaignSpec(runs=4, seed=1, corners=True, duration=20.0)
    with pytest.raises(mc.CampaignError, match=r"different campaign \(duration: 30.0 != 20.0\)"):
        mc.run_campaign(other, reference.path.parent, workers=1, progress=False, plots=False)
    with pytest.raises(mc.CampaignError, match="cannot load campaign file"):
        mc.load_campaign(tmp_path / "missing.npz")


def test_public_functions_document_every_argument():
    public = [getattr(m, n) for m in (mc, cli_montecarlo) for n in dir(m) if not n.startswith("_")
              and inspect.isfunction(getattr(m, n)) and getattr(m, n).__module__.startswith(m.__name__)]
    assert len(public) >= 15
    for fn in public:
        doc = inspect.getdoc(fn) or ""
        assert doc, f"{fn.__name__} has no docstring"
        for arg in inspect.signature(fn).parameters:
            assert arg in doc, f"{fn.__name__}: argument {arg!r} is not documented"


def test_a_study_file_campaign_starts_at_the_base_seed_it_is_given(tmp_path, capsys):
    """--seed with --study (or an aero --set) is the campaign's base seed too: runs seed S..S+N-1."""
    study = tmp_path / "mine.toml"
    from hsv_casadi.cli import main

    assert main(["study", "init", "--out", str(study)]) == 0
    capsys.readouterr()
    for flags in (["--study", str(study)], ["--set", "lift_alpha=0.49"]):
        out = tmp_path / f"mc{len(flags[1])}"
        assert main(["montecarlo", *flags, "--seed", "7", "--runs", "2", "--duration", "1", "--workers", "1",
                     "--no-plots", "--quiet", "--out", str(out)]) == 0
        assert sorted(p.name for p in (out / "runs").iterdir()) == ["seed-00007.json", "seed-00008.json"], flags


def test_a_duration_of_whole_periods_but_not_whole_log_intervals_is_flown(tmp_path, capsys):
    """0.27 s is 27 controller periods of 0.01 s but 5.4 log intervals of 0.05 s: the run is exactly that long
    (check_sampling asks only dt to divide the duration), so the campaign accepts it and records the run a
    direct 0.27-s simulation gives."""
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "1", "--seed", "2", "--duration", "0.27", "--workers", "1", "--no-plots",
                 "--quiet", "--out", str(out)]) == 0, capsys.readouterr().err
    record = mc.load_campaign(out / "campaign.npz").records[0]["metrics"][0]
    direct = simulate_scenario(dataclasses.replace(scenarios.SCENARIOS["paper-case2"], duration=0.27),
                               scenarios.SimulationOptions(seed=2), progress=False).metrics[0]
    assert record["max_abs_V_error_mps"] == direct["max_abs_V_error_mps"]


def test_a_dask_campaign_without_distributed_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    """The missing package is named up front: by the executor check itself, and by ``hsv montecarlo`` with exit 2
    and no output folder."""
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(mc.CampaignError, match="needs the 'distributed' package"):
        mc.check_executor("dask", None, None)
    mc.check_executor("local", 2, None)  # the local pool does not need it
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "2", "--duration", "1", "--executor", "dask", "--no-plots", "--quiet",
                 "--out", str(out)]) == 2
    assert "needs the 'distributed' package" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("field, value", [("kind", "corner"), ("seed", 4), ("corner", 3), ("reproduce", None)])
def test_a_record_whose_identity_disagrees_with_its_id_is_refused(field, value):
    """Each identity field on its own: the kind, the seed number, the reproduce command (a record that would be
    counted as another run, or could not be re-flown).  A seed record's corner field is not its identity."""
    record = _record("seed-00003")
    assert mc.validate_record(record) is record
    bad = dict(record, **{field: value})
    if field == "corner":
        assert mc.validate_record(bad) is bad
        return
    with pytest.raises(mc.CampaignError, match="has an inconsistent kind, seed/corner or reproduce field"):
        mc.validate_record(bad)
