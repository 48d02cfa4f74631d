"""``hsv bench --acceptance-rounds``: issue 11's ratios from interleaved rounds (timers stubbed: no timing is tested)."""
import contextlib
import io
import itertools

import pytest

from hsv_casadi.bench import acceptance
from hsv_casadi.cli.main import main


def _stubbed(process_times, campaign_times, reference_times):
    """Timers returning the given sequences; the references as {name: 800-s flight s}."""
    procs, camps, refs = iter(process_times), iter(campaign_times), iter(reference_times)
    calls = []

    def process():
        calls.append("process")
        return next(procs)

    def campaign(runs, workers):
        calls.append(("campaign", runs, workers))
        return next(camps)

    def references(seconds):
        calls.append(("references", seconds))
        return next(refs)

    return process, campaign, references, calls


def test_each_round_divides_the_mean_of_the_references_around_it():
    # Round 0: references 100/300 around a 0.5-s process and a 20-s campaign; round 1: 200/200, 1.0 s, 50 s.
    refs = [{"hand": 100.0, "ops": 50.0}, {"hand": 300.0, "ops": 70.0}, {"hand": 200.0, "ops": 60.0},
            {"hand": 200.0, "ops": 60.0}]
    process, campaign, references, calls = _stubbed([0.5, 1.0], [20.0, 50.0], refs)
    out = acceptance.interleaved_ratios(2, campaign_runs=100, campaign_workers=2, reference_s=1.5, process=process,
                                        campaign=campaign, references=references)
    assert calls == [("references", 1.5), "process", ("campaign", 100, 2), ("references", 1.5)] * 2  # interleaved
    r0, r1 = out["rounds"]
    assert r0["reference_800s_flight_s"] == {"hand": 200.0, "ops": 60.0}
    assert r0["reference_spread"]["hand"] == pytest.approx(3.0)
    assert r0["ratios"]["hand"] == {"whole_process": pytest.approx(400.0), "campaign": pytest.approx(1000.0)}
    assert r1["ratios"]["ops"] == {"whole_process": pytest.approx(60.0), "campaign": pytest.approx(120.0)}
    hand = out["summary"]["hand"]
    assert hand["whole_process"]["median"] == pytest.approx(300.0) and hand["whole_process"]["met"]
    assert hand["campaign"] == {"median": pytest.approx(700.0), "min": pytest.approx(400.0),
                                "max": pytest.approx(1000.0), "target": 700.0, "met": True}
    assert not out["summary"]["ops"]["whole_process"]["met"]  # median of 120x and 60x: 90x < 200x
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        acceptance.print_acceptance(out, {"hand": "hand-written NumPy loop"})
    text = printed.getvalue()
    assert "campaign vs the hand-written NumPy loop: median 700x (rounds 400-1000x), target 700x -> met" in text
    assert "whole_process vs the ops: median 90x (rounds 60-120x), target 200x -> NOT met" in text


def test_without_a_campaign_only_the_process_is_judged():
    process, campaign, references, calls = _stubbed([0.4], [], itertools.repeat({"hand": 120.0}))
    out = acceptance.interleaved_ratios(1, process=process, campaign=campaign, references=references)
    assert "campaign_s" not in out["rounds"][0] and not any(isinstance(c, tuple) and c[0] == "campaign" for c in calls)
    assert out["summary"]["hand"] == {"whole_process": {"median": pytest.approx(300.0), "min": pytest.approx(300.0),
                                                        "max": pytest.approx(300.0), "target": 200.0, "met": True}}
    with pytest.raises(ValueError, match="rounds"):
        acceptance.interleaved_ratios(0, process=process, campaign=campaign, references=references)


def test_reference_flights_scale_the_best_short_flight_to_800_s():
    times = iter([0.30, 0.20, 0.01, 0.02])
    timers = {"a": lambda s: {"wall_time_s": next(times)}, "b": lambda s: {"wall_time_s": next(times)}}
    assert acceptance.reference_flights(2.0, repeats=2, timers=timers) == {"a": pytest.approx(80.0),
                                                                          "b": pytest.approx(4.0)}


def test_the_flag_reaches_the_benchmark_and_is_range_checked(monkeypatch, capsys, tmp_path):
    import hsv_casadi.bench.benchmark as bench
    seen = {}
    monkeypatch.setattr(bench, "run_benchmark", lambda **kw: seen.update(kw) or {})
    monkeypatch.setattr(bench, "print_report", lambda report: None)
    assert main(["bench", "--acceptance-rounds", "3", "--out", str(tmp_path / "b.json")]) == 0
    assert seen["acceptance_rounds"] == 3
    assert main(["bench", "--acceptance-rounds", "21", "--out", str(tmp_path / "c.json")]) == 2
    assert "--acceptance-rounds = 21" in capsys.readouterr().err


def test_the_whole_process_time_is_the_best_of_the_asked_repeats_of_hsv_simulate_after_one_warm_run(monkeypatch):
    """whole_process_s: one warm-up run of the command, then best_process over exactly ``repeats`` runs of the
    same command in the same bytecode environment (processes stubbed: nothing is timed)."""
    warm, timed = [], []
    monkeypatch.setattr(acceptance.subprocess, "run", lambda cmd, **kw: warm.append((cmd, kw["env"])))

    def best_process(cmd, repeats, env=None):
        timed.append((cmd, repeats, env))
        return {"wall_time_s": 1.25, "cpu_time_s": 1.0}

    monkeypatch.setattr(acceptance, "best_process", best_process)
    assert acceptance.whole_process_s(5) == 1.25
    cmd, env = acceptance.simulate_command(nominal=True), acceptance.bytecode_env()
    assert warm == [(cmd, env)] and timed == [(cmd, 5, env)]
    assert "--nominal" in cmd and "--no-plots" in cmd and "PYTHONDONTWRITEBYTECODE" not in env


def test_the_campaign_time_is_time_campaigns_wall_time_for_the_asked_runs_and_workers(monkeypatch):
    calls = []

    def time_campaign(runs, workers):
        calls.append((runs, workers))
        return {"wall_time_s": 12.5, "cpu_time_s": 20.0}

    monkeypatch.setattr(acceptance, "time_campaign", time_campaign)
    assert acceptance.campaign_s(100, 2) == 12.5 and calls == [(100, 2)]


def test_each_round_flies_each_judged_reference_loop_twice_before_and_after_and_keeps_the_best(monkeypatch):
    """The default references of ``interleaved_ratios`` (``reference_flights`` with its default ``repeats=2``): each
    of the two NumPy loops of JUDGED_BY is flown twice before the target and twice after, the best of each pair
    scaled to the 800-s flight; the Python-float loop, not judged, is never flown (loops stubbed: nothing is timed)."""
    from hsv_casadi.bench import timing

    flown = []
    walls = {"numpy_handwritten_reference": iter([0.30, 0.20, 0.50, 0.40]),
             "numpy_reference": iter([0.9, 1.1, 0.7, 0.8])}

    def stub(key):
        def timer(seconds):
            flown.append((key, seconds))
            return {"wall_time_s": next(walls[key])}
        return timer

    for key, (what, _) in list(timing.REFERENCE_LOOPS.items()):
        monkeypatch.setitem(timing.REFERENCE_LOOPS, key, (what, stub(key)))
    out = acceptance.interleaved_ratios(1, reference_s=2.0, process=lambda: 0.5)
    hand, ops = ("numpy_handwritten_reference", 2.0), ("numpy_reference", 2.0)
    assert flown == [hand, hand, ops, ops, hand, hand, ops, ops]
    # best before 0.20 s and after 0.40 s of 2 s -> 80 s and 160 s per 800 s; NumPy-scalar 0.9/0.7 -> 360/280 s
    assert out["rounds"][0]["reference_800s_flight_s"] == {"numpy_handwritten_reference": pytest.approx(120.0),
                                                           "numpy_reference": pytest.approx(320.0)}
