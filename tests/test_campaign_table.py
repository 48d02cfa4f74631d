"""The campaign table (issue 23): runs.csv / runs.schema.json / runs.parquet of a real small campaign.

The analysis extra (pandas, pyarrow) is part of the test extra: these tests fail, never skip, without it.
"""
import dataclasses
import hashlib
import json
import math
import re
import sys

import numpy as np
import pandas as pd
import pytest

from hsv_casadi.cli import main
from sims import campaign as mc
from sims.campaign import table as tb

# 3 random realizations + the 32 corners, 4 s each: a real campaign, small.
SPEC = mc.CampaignSpec(runs=3, seed=7, corners=True, duration=4.0)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc-table")
    return mc.run_campaign(SPEC, out, workers=1, progress=False, plots=False)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_table_has_one_row_per_run_and_its_scalars_equal_the_campaign_files(small):
    out = small.path.parent
    assert set(small.table) == {"table", "table_schema", "table_parquet"}
    df = pd.read_csv(out / "runs.csv")  # plain pandas, as an engineer would
    c = mc.load_campaign(small.path)
    assert len(df) == SPEC.n_runs == 35 and list(df["id"]) == c.ids
    for name in mc.SCALARS:
        np.testing.assert_array_equal(df[name].to_numpy(float), c.scalar(name), err_msg=name)
    with np.load(small.path) as z:  # the campaign file's own per-run arrays, bit for bit
        np.testing.assert_array_equal(df["max_abs_gamma_error_deg"].to_numpy(float), z["max_abs_gamma_error_deg"])
        np.testing.assert_array_equal(df["max_abs_V_error_mps"].to_numpy(float), z["max_abs_V_error_mps"])
    corners = df[df["kind"] == "corner"]
    assert list(corners["corner"].astype(int)) == list(range(32)) and corners["seed"].isna().all()
    assert list(df[df["kind"] == "seed"]["seed"].astype(int)) == [7, 8, 9]
    for r in c.records:
        row = df[df["id"] == r["id"]].iloc[0]
        assert row["reproduce"] == r["reproduce"] and row["status"] == r["status"]
        for e in mc.spec.EFFECTORS:
            assert row[f"saturated_{e}_samples"] == sum(m.get(f"saturated_{e}_samples", 0) for m in r["metrics"])
        if r["kind"] == "corner":  # constant multipliers: mean = min = max = the corner's value
            for name, value in r["corner_multipliers"].items():
                assert row[f"{name}_mean"] == row[f"{name}_min"] == row[f"{name}_max"] == value
        else:
            for name in tb.campaign_parameters(c):
                assert row[f"{name}_min"] <= row[f"{name}_mean"] <= row[f"{name}_max"]
        assert row["wall_time_s"] > 0


def test_random_multiplier_statistics_are_the_runs_own_realization(small):
    from sims.scenarios import uncertainty_realization
    c = mc.load_campaign(small.path)
    t, v = uncertainty_realization(SPEC.effective_duration, SPEC.options("seed", 8))
    v = v[t <= SPEC.effective_duration]
    row = pd.read_csv(small.path.parent / "runs.csv").set_index("id").loc["seed-00008"]
    for j, name in enumerate(tb.campaign_parameters(c)):
        assert (row[f"{name}_mean"], row[f"{name}_min"], row[f"{name}_max"]) == (v[:, j].mean(), v[:, j].min(),
                                                                                v[:, j].max())


def test_schema_covers_every_column_with_type_unit_and_description_from_the_scalar_definitions(small):
    out = small.path.parent
    schema = json.loads((out / "runs.schema.json").read_text())
    header = (out / "runs.csv").read_text().splitlines()[0].split(",")
    assert [f["name"] for f in schema["fields"]] == header
    for f in schema["fields"]:
        assert f["type"] in ("string", "integer", "number"), f
        assert isinstance(f["unit"], str) and f["unit"], f
        assert isinstance(f["description"], str) and len(f["description"]) > 10, f
    by_name = {f["name"]: f for f in schema["fields"]}
    for name, (unit, description) in mc.SCALAR_FIELDS.items():  # the one definition
        assert by_name[name]["unit"] == unit and by_name[name]["description"].startswith(description)
    assert by_name["max_abs_gamma_error_deg"]["unit"] == "deg" and by_name["max_abs_V_error_mps"]["unit"] == "m/s"
    assert schema["primaryKey"] == ["id"] and schema["missingValues"] == [""]


def test_parquet_and_the_typed_reader_round_trip_equal_to_the_csv(small):
    out = small.path.parent
    typed = mc.read_table(out)
    parquet = pd.read_parquet(out / "runs.parquet")
    assert list(parquet.columns) == list(typed.columns)
    for col in typed.columns:
        a, b = typed[col], parquet[col]
        if a.dtype == object:
            assert list(a.fillna("")) == list(b.fillna("")), col
        else:
            np.testing.assert_array_equal(a.to_numpy(float, na_value=np.nan), b.to_numpy(float, na_value=np.nan),
                                          err_msg=col)
    assert str(typed["seed"].dtype) == "Int64" and typed.attrs["units"]["max_abs_V_error_mps"] == "m/s"


def test_strings_are_sanitized_and_failed_runs_are_rows_with_empty_scalars(small, tmp_path):
    c = mc.load_campaign(small.path)
    bad = dict(c.records[1], status="diverged", metrics=[], diverged_at_s=1.25,
               message="boom\x1b[31m red\nsecond line\tand a tab")
    c = dataclasses.replace(c, records=[c.records[0], bad] + c.records[2:])
    paths = mc.write_table(c, tmp_path, {})
    text = paths["table"].read_text()
    assert not re.search(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\t]", text)
    assert len(text.splitlines()) == 1 + SPEC.n_runs  # no cell spans lines
    df = pd.read_csv(paths["table"])
    row = df.iloc[1]
    assert row["status"] == "diverged" and row["diverged_at_s"] == 1.25
    assert row["message"] == "boom\\x1b[31m red\\x0asecond line\\x09and a tab"
    assert all(math.isnan(row[k]) for k in mc.SCALARS) and math.isnan(row["wall_time_s"])


def test_load_writes_the_table_of_an_old_campaign_and_leaves_its_files_byte_identical(small, tmp_path, capsys):
    out = small.path.parent
    before = {p.name: _sha(p) for p in out.iterdir() if p.is_file() and not p.name.startswith("runs.")}
    csv_before = (out / "runs.csv").read_bytes()
    for name in ("runs.csv", "runs.schema.json", "runs.parquet"):
        (out / name).unlink()  # an old campaign: no table yet
    assert main(["montecarlo", "--load", str(small.path), "--table", "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'runs.csv'}" in printed
    assert (out / "runs.csv").read_bytes() == csv_before  # the same table, wall times from timing.json
    assert {p.name: _sha(p) for p in out.iterdir() if p.is_file() and not p.name.startswith("runs.")} == before
    assert main(["montecarlo", "--load", str(small.path), "--table", "--no-plots", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "runs.csv").read_bytes() == csv_before
    assert main(["montecarlo", "--runs", "1", "--table", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--table goes with --load" in err[0]


def test_the_run_files_multiplier_statistics_equal_the_realizations_sampled_again(small):
    out = small.path.parent
    c = mc.load_campaign(small.path)
    saved = mc.load_run(out, SPEC, "seed-00007")
    assert set(saved["multipliers"]) == set(tb.campaign_parameters(c))
    assert tb.multiplier_statistics(c, out) == tb.multiplier_statistics(c)  # stored == sampled again, bit for bit
    assert tb.table_rows(c, {}, out) == tb.table_rows(c, {})


@pytest.mark.parametrize("missing", ["pandas", "pyarrow"])
def test_without_the_analysis_extra_the_table_is_csv_and_schema_only(small, tmp_path, monkeypatch, missing):
    """runs.parquet needs both pandas and pyarrow: without either one the default writes the CSV and its schema,
    and no parquet file."""
    assert tb.analysis_available()  # this machine has the extra
    monkeypatch.setitem(sys.modules, missing, None)  # as if not installed
    assert not tb.analysis_available()
    campaign = mc.load_campaign(small.path)
    paths = tb.write_table(campaign, tmp_path, mc.read_timing(small.path.parent))
    assert set(paths) == {"table", "table_schema"} and not (tmp_path / "runs.parquet").exists()
    assert (tmp_path / "runs.csv").read_bytes() == (small.path.parent / "runs.csv").read_bytes()
