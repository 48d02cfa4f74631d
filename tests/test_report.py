"""hsv report (issue 23): one self-contained HTML page of a real run and of a real campaign with failed runs.

The browser checks are in tests/test_report_browser.py (headless Chromium).
"""
import html
import json
import math
import os
import re
import time

import numpy as np
import pandas as pd
import pytest

from hsv_casadi.cli import main
from sims import campaign as mc
from sims import report as rp

SPEC = mc.CampaignSpec(runs=14, seed=3, duration=2.0)
DIVERGED, INVALID = "seed-00005", "seed-00008"


def make_run(folder):
    """A real paper-case2 run of 3 s with its report (hsv simulate --report)."""
    assert main(["simulate", "--duration", "3", "--out", str(folder), "--quiet", "--no-plots", "--report"]) == 0
    return folder


def make_campaign(folder):
    """A real 14-run campaign of 2 s in which one run is made diverged and one invalid, with its table and report."""
    mc.run_campaign(SPEC, folder, workers=1, progress=False, plots=False)
    for rid, change in ((DIVERGED, {"status": "diverged", "metrics": [], "diverged_at_s": 1.5,
                                    "message": "simulation stopped at t = 1.5000 s: <b>NaN</b> \x1b[31m"}),
                        (INVALID, None)):
        path = mc.run_path(folder, rid)
        doc = json.loads(path.read_text())
        if change is None:
            doc["record"]["metrics"][0]["max_abs_V_error_mps"] = math.nan
        else:
            doc["record"].update(change)
        path.write_text(json.dumps(doc))
    mc.build_campaign_file(folder, SPEC)
    campaign = mc.load_campaign(folder / "campaign.npz")
    mc.write_table(campaign, folder)
    assert main(["report", str(folder)]) == 0
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return make_run(tmp_path_factory.mktemp("report-run") / "case2")


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    return make_campaign(tmp_path_factory.mktemp("report-mc"))


def self_contained(text: str) -> None:
    """No address to fetch, no external resource, no script; the strict policy in the page."""
    assert not re.search(r"https?://", text), re.search(r".{40}https?://.{40}", text)
    assert not re.search(r"<(img|script|link|iframe|object|embed)\b", text, re.I)
    assert not re.search(r"\s(src|srcset)=", text, re.I)
    assert not re.search(r"url\((?!#)", text)  # only references inside the page (SVG clip paths)
    assert re.search(r"<meta http-equiv=\"Content-Security-Policy\" content=\"default-src &#39;none&#39;", text)


def summary_cells(text: str) -> dict:
    """{metric key: (shown text, exact value)} of the run report's summary table."""
    cells = re.findall(r'<td class="num" data-key="([^"]+)" data-value="([^"]*)">([^<]*)</td>', text)
    return {k: (shown, json.loads(html.unescape(v))) for k, v, shown in cells}


def worst_ids(text: str) -> list:
    part = text[text.index('id="worst-table"'):]
    part = part[:part.index("</table>")]
    return re.findall(r'<td class="run-id">([^<]*)</td>', part)


def table_worst(folder, n=rp.N_WORST) -> list:
    df = pd.read_csv(folder / "runs.csv")
    df = df[np.isfinite(df["max_abs_gamma_error_deg"])]
    return list(df.sort_values("max_abs_gamma_error_deg", ascending=False, kind="stable")["id"][:n])


def test_run_report_is_self_contained_and_its_summary_is_metrics_json(run_dir):
    text = (run_dir / "report.html").read_text()
    self_contained(text)
    metrics = json.loads((run_dir / "metrics.json").read_text())["runs"][0]
    cells = summary_cells(text)
    assert len(cells) == len(rp.RUN_COLUMNS)
    for key, (shown, value) in cells.items():
        assert value == metrics[key], key
        assert shown == format(metrics[key], ".6g"), key
    assert text.count("<svg ") == 4 and "paper-case2" in text and "No failures" not in text
    assert 'id="no-failures"' in text  # nothing failed, and the page says so
    manifest = json.loads((run_dir / "hsv-export.json").read_text())
    assert "report.html" in json.dumps(manifest)


def test_campaign_report_lists_worst_failed_diverged_and_invalid_runs(campaign_dir):
    text = (campaign_dir / "report.html").read_text()
    self_contained(text)
    assert worst_ids(text) == table_worst(campaign_dir) and len(worst_ids(text)) == rp.N_WORST
    failed = text[text.index('id="failed-table"'):]
    failed = failed[:failed.index("</table>")]
    assert re.findall(r'<td class="run-id">([^<]*)</td>', failed) == [DIVERGED, INVALID]
    assert "&lt;b&gt;NaN&lt;/b&gt; \\x1b[31m" in failed and "\x1b" not in text  # escaped, control shown
    assert "invalid run record: metric max_abs_V_error_mps of kappa run 1 is nan" in failed
    assert "hsv simulate --scenario paper-case2 --seed 5" in failed
    assert text.count("<svg ") == 3 and "3.5 % of the step" in text
    counts = dict(re.findall(r'<td class="num" data-count="([^"]+)">(\d+)</td>', text))
    assert counts["runs"] == "14" and counts["diverged"] == "1" and counts["invalid records"] == "1"


def test_study_values_differing_from_the_paper_come_first(run_dir, tmp_path):
    out = tmp_path / "lim"
    assert main(["simulate", "--duration", "2", "--out", str(out), "--quiet", "--no-plots",
                 "--set", "elevator_limit=0.2", "--allocator", "qp"]) == 0
    assert main(["report", str(out), "--out", str(tmp_path / "lim.html")]) == 0
    text = (tmp_path / "lim.html").read_text()
    differ = text[text.index('id="study-differ"'):]
    differ = differ[:differ.index("</table>")]
    keys = re.findall(r"<tr><td><code>([^<]+)</code>", differ)
    assert "vehicle.elevator_limit" in keys and "controller.allocator" in keys and "scenario.duration" in keys
    assert "vehicle.mass" not in keys
    base = (run_dir / "report.html").read_text()
    assert "<code>vehicle.mass</code>" in base[base.index('id="study-all"'):]


def test_bad_input_is_one_line_and_exit_2(campaign_dir, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "trunc").mkdir()
    data = (campaign_dir / "campaign.npz").read_bytes()
    (tmp_path / "trunc" / "campaign.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "foreign").mkdir()
    np.savez(tmp_path / "foreign" / "campaign.npz", t=np.arange(3.0))
    (tmp_path / "link.html").symlink_to(tmp_path / "elsewhere.html")
    cases = [([str(tmp_path / "empty")], "holds no results"), ([str(tmp_path / "missing")], "no such folder"),
             ([str(tmp_path / "trunc")], "truncated or damaged"), ([str(tmp_path / "foreign")], "no meta_json member"),
             ([str(campaign_dir), "--out", str(tmp_path / "link.html")], "link"),
             ([str(campaign_dir), "--out", str(tmp_path / "no" / "such" / "dir.html")], "")]
    for argv, needle in cases:
        capsys.readouterr()
        assert main(["report", *argv]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hsv report: error: ") and needle in err[0], (argv, err)
    assert not (tmp_path / "elsewhere.html").exists()


def test_a_report_added_to_a_run_output_joins_its_manifest_and_never_overwrites_a_users_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "1", "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert main(["report", str(out)]) == 0
    manifest = json.loads((out / "hsv-export.json").read_text())
    assert "report.html" in manifest["files"]
    assert main(["report", str(out)]) == 0  # again: its own file
    assert main(["simulate", "--duration", "1", "--out", str(out), "--quiet", "--no-plots", "--report"]) == 0
    (out / "report.html").write_text("my notes")  # now the user's
    capsys.readouterr()
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write" in err[0] and (out / "report.html").read_text() == "my notes"


def test_montecarlo_report_flag_writes_it_at_the_end(tmp_path):
    assert main(["montecarlo", "--runs", "2", "--seed", "1", "--duration", "1", "--workers", "1", "--quiet",
                 "--no-plots", "--report", "--out", str(tmp_path)]) == 0
    self_contained((tmp_path / "report.html").read_text())


def _fake_result(spec, rid, rng):
    kind, number = mc.parse_run_id(rid, spec.n_corners)
    g = float(rng.lognormal(-3, 0.5))
    m = {"max_abs_gamma_error_deg": g, "max_abs_V_error_mps": 40 * g, "gamma_error_pct_of_step": g / 0.008,
         "rms_gamma_error_deg": g / 3, "rms_V_error_mps": 12 * g, "delta_e_min_deg": -3.0, "delta_e_max_deg": 2.0,
         "phi_min_deg": -1.0, "phi_max_deg": 4.0, "beta_c_max": 0.3, "saturated_throttle_samples": 0,
         "saturated_elevator_samples": int(rng.integers(0, 3)), "saturated_nozzle_samples": 0}
    env = rng.random(spec.n_envelope).astype(np.float32) * g
    return {"id": rid, "kind": kind, "seed": number if kind == "seed" else None,
            "corner": number if kind == "corner" else None, "status": "ok", "message": None, "metrics": [m],
            "diverged_at_s": None, "reproduce": spec.reproduce_command(rid),
            "envelopes": {"abs_V_error_mps": 40 * env, "abs_gamma_error_deg": env}, "timing": {}}


LARGE = mc.CampaignSpec(runs=1000, seed=1, corners=True)


@pytest.fixture(scope="module")
def large_campaign(tmp_path_factory):
    """1000 realizations + 32 corners of 800 s: the records synthetic, the run files and campaign file real."""
    out = tmp_path_factory.mktemp("mc-1032")
    rng = np.random.default_rng(0)
    for rid in LARGE.run_ids():
        mc.save_run(out, LARGE, _fake_result(LARGE, rid, rng))
    mc.build_campaign_file(out, LARGE)
    return out


def test_the_table_of_a_1032_run_campaign_has_1032_rows_equal_to_the_campaign_file(large_campaign):
    assert main(["montecarlo", "--load", str(large_campaign / "campaign.npz"), "--table", "--no-plots"]) == 0
    df = pd.read_csv(large_campaign / "runs.csv")
    c = mc.load_campaign(large_campaign / "campaign.npz")
    assert len(df) == 1032 and list(df["id"]) == c.ids
    for name in mc.SCALARS:
        np.testing.assert_array_equal(df[name].to_numpy(float), c.scalar(name), err_msg=name)
    schema = json.loads((large_campaign / "runs.schema.json").read_text())
    assert [f["name"] for f in schema["fields"]] == list(df.columns) and all(f["unit"] for f in schema["fields"])


def test_report_of_a_1032_run_campaign_takes_under_10_s_and_5_mb(large_campaign):
    tmp_path = large_campaign
    # CPU time of this process: the wall time on a shared 2-core machine measures the other jobs too.
    t0, c0 = time.perf_counter(), time.process_time()
    assert main(["report", str(tmp_path)]) == 0
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    size = os.path.getsize(tmp_path / "report.html")
    print(f"report of 1032 runs: {cpu:.2f} s CPU ({elapsed:.2f} s wall), {size / 1e6:.2f} MB")
    assert cpu < 10 and size < 5e6
    assert len(worst_ids((tmp_path / "report.html").read_text())) == rp.N_WORST


def test_the_example_report_in_docs_is_self_contained():
    from pathlib import Path
    docs = Path(__file__).resolve().parents[1] / "docs" / "report-example"
    text = (docs / "paper-case2.html").read_text()
    self_contained(text)
    assert "paper-case2" in text and text.count("<svg ") == 4
    assert (docs / "paper-case2.png").read_bytes()[:4] == b"\x89PNG"


def test_a_run_saved_into_a_new_campaign_folder_is_read_back_whole(tmp_path):
    """``save_run`` makes the folder it writes into (``runs/``) and writes a file ``load_run`` returns unchanged."""
    spec = mc.CampaignSpec(runs=2, seed=4, duration=2.0)
    out = tmp_path / "new" / "campaign"
    rid = spec.run_ids()[1]
    result = _fake_result(spec, rid, np.random.default_rng(3))
    path = mc.save_run(out, spec, result)
    assert path == mc.run_path(out, rid) == out / "runs" / f"{rid}.json" and path.is_file()
    back = mc.load_run(out, spec, rid)
    assert back["record"]["id"] == rid and back["record"]["metrics"] == result["metrics"]
    for k, v in result["envelopes"].items():
        assert np.array_equal(back["envelopes"][k], v), k
    assert mc.load_run(out, spec, spec.run_ids()[0]) is None  # the other run was never saved


def test_the_campaign_summary_lists_its_thresholds_and_failing_runs_from_the_aggregates(tmp_path):
    """format_summary's threshold line and failing-run list, checked against the stored aggregates: 25 synthetic
    runs, a gamma threshold most of them fail, the default of at most 20 listed and the rest counted."""
    spec = mc.CampaignSpec(runs=25, seed=1, duration=2.0)
    rng = np.random.default_rng(5)
    for rid in spec.run_ids():
        mc.save_run(tmp_path, spec, _fake_result(spec, rid, rng))
    limit = 0.02
    campaign = mc.load_campaign(mc.build_campaign_file(tmp_path, spec, {"max_abs_gamma_error_deg": limit}))
    failing = campaign.aggregates["failing_runs"]
    gammas = {r["id"]: r["metrics"][0]["max_abs_gamma_error_deg"] for r in campaign.records}
    assert [f["id"] for f in failing] == [i for i in spec.run_ids() if gammas[i] > limit]  # recomputed here
    assert 20 < len(failing) < 25  # some pass: the list is a selection
    lines = mc.format_summary(campaign).splitlines()
    assert "  thresholds: max_abs_gamma_error_deg <= 0.02" in lines
    assert f"  failing runs: {len(failing)} of 25" in lines
    listed = [ln.split()[0] for ln in lines if ln.startswith("    seed-")]
    assert listed == [f["id"] for f in failing[:20]]
    assert f"    ... and {len(failing) - 20} more (all are in the aggregate JSON, --json)" in lines
    assert [ln.split()[0] for ln in mc.format_summary(campaign, max_failing=3).splitlines()
            if ln.startswith("    seed-")] == [f["id"] for f in failing[:3]]
