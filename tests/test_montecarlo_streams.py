"""``hsv montecarlo``'s streams: what it is doing goes to stderr, so that stdout holds only the summary or --json."""
import json

from hsv_casadi.cli import main


def test_the_campaign_announcement_is_on_stderr_and_stdout_is_the_json(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "1", "--duration", "0.2", "--no-plots", "--workers", "1", "--json",
                 "--out", str(out)]) == 0
    streams = capsys.readouterr()
    assert f"hsv montecarlo: 1 runs of paper-case2 into {out} (local pool)" in streams.err.splitlines()
    assert json.loads(streams.out)["runs"] == 1  # nothing else on stdout
