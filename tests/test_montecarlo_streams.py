"""``hsv montecarlo``'s streams: what it is doing goes to stderr, so that stdout holds only the summary or --json."""
import dataclasses
import json

from hsv_casadi.cli import main
from sims import SCENARIOS, SimulationOptions, simulate_scenario
from sims import campaign as mc


def test_the_campaign_announcement_is_on_stderr_and_stdout_is_the_json(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "1", "--duration", "0.2", "--no-plots", "--workers", "1", "--json",
                 "--out", str(out)]) == 0
    streams = capsys.readouterr()
    assert f"hsv montecarlo: 1 runs of paper-case2 into {out} (local pool)" in streams.err.splitlines()
    assert json.loads(streams.out)["runs"] == 1  # nothing else on stdout


def test_campaign_records_hold_the_run_metrics_except_wall_time_and_the_step_responses(tmp_path):
    """The campaign file's records are deterministic and keep their format: metrics.json's names without
    wall_time_s and reference_steps (those stay in each run's own metrics.json)."""
    spec = mc.CampaignSpec(runs=1, seed=4, duration=120.0)
    mc.run_campaign(spec, tmp_path / "mc", workers=1, progress=False, plots=False)
    campaign = mc.load_campaign(tmp_path / "mc" / "campaign.npz")
    direct = simulate_scenario(dataclasses.replace(SCENARIOS["paper-case2"], duration=120.0),
                               SimulationOptions(seed=4), progress=False).metrics[0]
    assert len(direct["reference_steps"]) == 2  # the V and gamma steps at 100 s
    record = campaign.records[0]["metrics"][0]
    assert set(record) == set(direct) - {"wall_time_s", "reference_steps"}
    assert record["max_abs_V_error_mps"] == direct["max_abs_V_error_mps"]
