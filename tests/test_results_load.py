"""Labelled results (issue 23): hsv_casadi.results.load of a real run folder and of a real campaign.

The analysis extra (pandas, pyarrow, xarray, h5netcdf) is part of the test extra: these tests fail, never
skip, without it.
"""
import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from hsv_casadi import results
from hsv_casadi.cli import main
from hsv_casadi.core.errors import ResultsError
from hsv_casadi.core.uncertain import PAPER_PARAMETERS
from sims import campaign as mc
from sims.signals import SIGNALS


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A real paper-case2 run of 3 s, with histories.nc (--format netcdf)."""
    out = tmp_path_factory.mktemp("run") / "case2"
    assert main(["simulate", "--duration", "3", "--out", str(out), "--quiet", "--no-plots", "--format", "netcdf"]) == 0
    return out


def test_a_run_folder_loads_as_a_dataset_with_units_long_names_and_the_study(run_dir):
    ds = results.load(run_dir)
    assert isinstance(ds, xr.Dataset)
    assert ds["gamma"].attrs["units"] == "rad" and ds["V"].attrs["units"] == "m/s"
    assert ds["time"].attrs["units"] == "s" and ds.sizes["run"] == 1
    for name, var in ds.data_vars.items():
        assert var.attrs["units"] != "unknown" and var.attrs["long_name"], name
        assert name in SIGNALS, name
    for j, name in enumerate(PAPER_PARAMETERS):  # the registry's names, the npz key kept
        assert ds[name].attrs["histories_npz_key"] == f"p{j}"
    assert "p0" not in ds
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert ds.attrs["scenario"] == metrics["scenario"] == "paper-case2"
    assert ds.attrs["study_toml"] == (run_dir / "study.toml").read_text()
    assert json.loads(ds.attrs["metrics_json"]) == metrics["runs"]


def test_dataset_and_netcdf_round_trip_equal_to_the_numpy_file(run_dir):
    ds = results.load(run_dir)
    nc = results.load(run_dir / "histories.nc")
    with np.load(run_dir / "histories.npz", allow_pickle=False) as z:
        assert list(ds["run"].values) == list(z["labels"])
        np.testing.assert_array_equal(ds["time"].values, z["run0/t"])
        np.testing.assert_array_equal(nc["time"].values, z["run0/t"])
        for name, var in ds.data_vars.items():
            key = var.attrs.get("histories_npz_key", name)
            np.testing.assert_array_equal(var.values[0], z[f"run0/{key}"], err_msg=name)
            np.testing.assert_array_equal(nc[name].values[0], z[f"run0/{key}"], err_msg=name)
            assert nc[name].attrs["units"] == var.attrs["units"]
    assert nc.attrs["study_toml"] == ds.attrs["study_toml"]


def test_netcdf_is_written_beside_the_unchanged_files(run_dir, tmp_path):
    plain = tmp_path / "plain"
    assert main(["simulate", "--duration", "3", "--out", str(plain), "--quiet", "--no-plots"]) == 0
    assert not (plain / "histories.nc").exists()
    for name in ("histories.npz", "uncertainty.csv", "study.toml"):  # the same bytes, histories.nc or not
        assert (plain / name).read_bytes() == (run_dir / name).read_bytes(), name
    manifest = json.loads((run_dir / "hsv-export.json").read_text())
    assert "histories.nc" in json.dumps(manifest)


def test_a_campaign_loads_as_its_table(tmp_path):
    spec = mc.CampaignSpec(runs=2, seed=3, duration=2.0)
    outcome = mc.run_campaign(spec, tmp_path, workers=1, progress=False, plots=False)
    frame = results.load(tmp_path)
    assert isinstance(frame, pd.DataFrame) and list(frame["id"]) == ["seed-00003", "seed-00004"]
    np.testing.assert_array_equal(frame["max_abs_V_error_mps"].to_numpy(float),
                                  outcome.campaign.scalar("max_abs_V_error_mps"))
    assert frame.attrs["units"]["max_abs_gamma_error_deg"] == "deg"
    for name in ("runs.csv", "runs.schema.json", "runs.parquet"):
        (tmp_path / name).unlink()
    again = results.load(tmp_path / "campaign.npz")  # an old campaign: the table computed, nothing written
    assert not (tmp_path / "runs.csv").exists()
    pd.testing.assert_frame_equal(again.drop(columns="wall_time_s"), frame.drop(columns="wall_time_s"),
                                  check_dtype=False)


def test_a_folder_without_results_or_a_foreign_file_is_one_project_error(tmp_path):
    with pytest.raises(ResultsError, match="holds no results"):
        results.load(tmp_path)
    (tmp_path / "notes.nc").write_text("not netcdf")
    with pytest.raises(ResultsError, match="not a netCDF results file"):
        results.load(tmp_path / "notes.nc")
    (tmp_path / "campaign.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ResultsError, match="campaign"):
        results.load(tmp_path)


def test_the_datasets_metrics_text_is_canonical_whatever_the_key_order_of_metrics_json(run_dir, tmp_path):
    """metrics_json is the runs' metrics with sorted keys: a metrics.json rewritten in another key order (by hand,
    by another tool) gives the same attribute, so equal metrics give equal NetCDF attributes."""
    import shutil

    copy = tmp_path / "case2"
    shutil.copytree(run_dir, copy)
    metrics = json.loads((copy / "metrics.json").read_text())
    metrics["runs"] = [dict(reversed(list(r.items()))) for r in metrics["runs"]]
    (copy / "metrics.json").write_text(json.dumps(metrics))
    text = results.load(copy).attrs["metrics_json"]
    assert text == results.load(run_dir).attrs["metrics_json"] == json.dumps(metrics["runs"], sort_keys=True)
    assert list(json.loads(text)[0]) == sorted(metrics["runs"][0])


def test_an_unreadable_metrics_file_is_one_project_error_naming_it(tmp_path):
    from sims.results import read_metrics

    (tmp_path / "metrics.json").mkdir()  # a folder where the file should be: reading it is an OSError
    with pytest.raises(ResultsError, match=r"cannot read .*metrics\.json: Is a directory"):
        read_metrics(tmp_path)
    with pytest.raises(ResultsError, match=r"cannot read .*metrics\.json: No such file"):
        read_metrics(tmp_path / "absent")
