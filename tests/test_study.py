"""Study files (sims/study.py, sims/scenario_files.py), the controller registry and ``--study`` on the CLI."""
import dataclasses
import hashlib
import json
import math
import re

import numpy as np
import pytest

from hsv_casadi.cli import main
from hsv_casadi.core import registry
from hsv_casadi.core.params import AeroCoefficients, VehicleParams
from hsv_casadi.core.tables import StudyFileError
from sims.scenarios import SCENARIOS, KappaSchedule, Scenario, SimulationOptions
from sims.study import Study, reference_markdown

from . import reference_model
from .conftest import NOMINAL_H, NOMINAL_V


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------ the shipped studies

def test_shipped_studies_are_the_paper_scenarios_as_written_before_they_were_files():
    # The paper's two studies as sims/scenarios.py defined them in code (the oracle: Sections 4.2, 4.3).
    case1 = Scenario("paper-case1", "Section 4.2: constant allocation settings",
                     tuple(KappaSchedule(k) for k in (0.0, 0.3, 0.6, 1.0)))
    case2 = Scenario("paper-case2", "Section 4.3: mode transitions", (KappaSchedule(0.2, (280.0, 550.0), (0.6, -0.3)),))
    assert list(SCENARIOS) == ["envelope-sweep", "paper-case1", "paper-case2"]  # envelope-sweep: beyond the paper
    assert SCENARIOS["paper-case1"] == case1 and SCENARIOS["paper-case2"] == case2
    assert case2.duration == 800.0 and case2.altitude == 33528.0 and case2.reference.V0 == 4590.28
    assert Study.from_scenario("paper-case2") == Study(case2, SimulationOptions())


def test_the_command_line_lists_the_shipped_studies_without_importing_sims():
    from hsv_casadi.cli.study_args import DEFAULT_STUDY, shipped_study_names
    from sims import study
    assert shipped_study_names() == tuple(SCENARIOS) and DEFAULT_STUDY == study.DEFAULT_STUDY


def test_a_complete_file_holds_every_field_and_reads_back_to_the_same_study(tmp_path):
    study = Study.from_scenario("paper-case1").replace(controller={"kind": "l1-scheduled"})
    text = study.to_toml()
    for cls, section in ((VehicleParams, "vehicle"), (AeroCoefficients, "aero")):
        body = text.split(f"[{section}]\n", 1)[1].split("\n[", 1)[0]
        assert [line.split(" = ")[0] for line in body.splitlines() if " = " in line and not line.startswith("#")] \
            == [f.name for f in dataclasses.fields(cls)]
    assert "[controller.kind_settings]" in text and "gain_schedule = true" in text
    assert "# unit kg; valid (0, 1e+09]; [WS2000]: m = 9375 slug" in text  # unit, range and source of each key
    path = study.save(tmp_path / "s.toml")
    again = Study.load(path)
    assert again == study and again.sha256 == study.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(FileExistsError):
        study.save(path)  # never overwritten


def test_keys_left_out_take_the_defaults_and_given_keys_reach_the_options(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[scenario]\nname = "mine"\nduration = 12.5\n[[scenario.runs]]\ninitial = 0.4\n'
                    '[vehicle]\nmass = 150000.0\n[aero]\nlift_alpha = 0.58\n[controller]\nallocator = "qp"\n'
                    '[controller.qp]\nelevator_rate_limit = 0.5\n[uncertainty]\ncorrelation_time = 3.0\n'
                    'uncertainty_corner = 7\n[simulation]\nsubsteps = 2\nstart = "uncertain-trim"\n')
    s = Study.load(path)
    o = s.options
    assert (s.scenario.name, s.scenario.duration, s.scenario.runs) == ("mine", 12.5, (KappaSchedule(0.4),))
    assert s.scenario.reference == SCENARIOS["paper-case2"].reference  # left out: the default
    assert o.params == VehicleParams(mass=150000.0) and o.aero == AeroCoefficients(lift_alpha=0.58)
    assert o.controller.allocator == "qp" and o.controller.qp.elevator_rate_limit == 0.5
    assert o.controller.qp.nozzle_rate_limit == SimulationOptions().controller.qp.nozzle_rate_limit
    assert o.uncertainty.correlation_time == 3.0 and o.uncertainty_corner == 7 and not o.nominal
    assert (o.substeps, o.start, o.seed, o.controller_kind) == (2, "uncertain-trim", 1, "l1")


@pytest.mark.parametrize("text, message", [
    ("[vehical]\nmass = 1.0\n", "unknown key 'vehical' (did you mean vehicle?)"),
    ("[vehicle]\nmas = 1.0\n", "[vehicle]: unknown key 'mas' (did you mean mass?)"),
    ("[aero]\nlift_alpa = 0.6\n", "(did you mean lift_alpha?)"),
    ('[vehicle]\nmass = "heavy"\n', "[vehicle] mass: expected a number, got a string 'heavy'"),
    ("[vehicle]\nmass = true\n", "[vehicle] mass: expected a number, got a boolean"),
    ("[vehicle]\nmass = -5.0\n", "mass = -5 kg is outside its valid range (0, 1e+09] kg"),
    ("[aero]\nlift_alpha = 70.0\n", "lift_alpha = 70 1/rad is outside its valid range (0, 6.203] 1/rad"),
    ("[simulation]\nsubsteps = 1.5\n", "[simulation] substeps: expected an integer"),
    ('[controller]\nkind = "l1-sheduled"\n', "kind 'l1-sheduled' is not valid (did you mean 'l1-scheduled'?)"),
    ('[controller]\nallocator = "pq"\n', "allocator must be one of"),
    ('[controller.kind_settings]\ngain_schedule = false\n', "controller 'l1' has no settings of its own"),
    ("[[scenario.runs]]\ninitial = 1.5\n", "kappa schedule levels [1.5] must stay in [0, 1]"),
    ("[uncertainty]\nnominal = true\nuncertainty_corner = 3\n", "mutually exclusive"),
    ('format = "hsv-campaign"\n[spec]\nruns = 3\n', "top-level key 'format' must be a section"),
    ("[spec]\nruns = 3\n", "unknown key 'spec'"),
    ("mass = = 3\n", "not a TOML file"),
    ('[scenario]\nname = "../../etc"\n', "name"),
])
def test_bad_study_files_get_one_line_naming_what_is_wrong(text, message, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(StudyFileError) as err:
        Study.load(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    code, out, err_text = _run(["simulate", "--study", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err_text.splitlines()) == 1 and message in err_text, err_text
    assert not (tmp_path / "o").exists()


def test_files_that_are_not_study_files_are_refused_before_reading_them_whole(tmp_path, capsys):
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as f:
        f.truncate(100 * 1024 * 1024)  # 100 MB (sparse): refused by its size
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"[vehicle]\nmass = 1\xff\xfe\n")
    for path, message in ((huge, "a study file is at most 1048576 bytes"), (binary, "is not UTF-8 text"),
                          (tmp_path / "missing.toml", "does not exist"), (tmp_path, "is not a regular file")):
        code, _, err = _run(["simulate", "--study", str(path)], capsys)
        assert code == 2 and message in err and len(err.splitlines()) == 1, err


# ------------------------------------------------------------------ the command line

def _arrays(folder):
    with np.load(folder / "histories.npz") as z:
        return {k: z[k] for k in z.files}


def _same_run(a, b):
    ha, hb = _arrays(a), _arrays(b)
    assert sorted(ha) == sorted(hb)
    for k in ha:
        assert ha[k].dtype == hb[k].dtype and np.array_equal(ha[k], hb[k], equal_nan=ha[k].dtype.kind == "f"), k
    assert (a / "uncertainty.csv").read_bytes() == (b / "uncertainty.csv").read_bytes()


def test_study_init_then_simulate_equals_the_scenario_flag_byte_for_byte_and_reruns_from_its_record(tmp_path, capsys):
    code, out, _ = _run(["study", "init", "--from", "paper-case2", "--out", str(tmp_path / "my.toml")], capsys)
    assert code == 0 and out.strip() == str(tmp_path / "my.toml")
    flags = ["--seed", "3", "--duration", "2", "--no-plots", "--quiet"]
    assert _run(["simulate", "--study", str(tmp_path / "my.toml"), *flags, "--out", str(tmp_path / "a")], capsys)[0] == 0
    assert _run(["simulate", "--scenario", "paper-case2", *flags, "--out", str(tmp_path / "b")], capsys)[0] == 0
    _same_run(tmp_path / "a", tmp_path / "b")
    record = tmp_path / "a" / "study.toml"
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["study_sha256"] == hashlib.sha256(record.read_bytes()).hexdigest()
    resolved = Study.load(record)  # every value after the flags
    assert resolved.scenario.duration == 2.0 and resolved.options.seed == 3
    assert _run(["simulate", "--study", str(record), "--no-plots", "--quiet", "--out", str(tmp_path / "c")], capsys)[0] == 0
    _same_run(tmp_path / "a", tmp_path / "c")
    assert (tmp_path / "c" / "study.toml").read_bytes() == record.read_bytes()


def test_flags_override_the_file_only_when_given(tmp_path, capsys, monkeypatch):
    import sims.scenarios
    path = tmp_path / "s.toml"
    path.write_text('[controller]\nallocator = "qp"\ndt = 0.002\n[uncertainty]\nseed = 9\n[simulation]\nsubsteps = 2\n')
    seen = []

    def stub(scenario, options, progress=True):
        seen.append(options)
        raise KeyboardInterrupt

    monkeypatch.setattr(sims.scenarios, "simulate_scenario", stub)
    for extra in ([], ["--allocator", "closed-form", "--dt", "0.001", "--seed", "4", "--substeps", "1"], ["--nominal"]):
        assert _run(["simulate", "--study", str(path), "--duration", "1", "--out", str(tmp_path / "o"), *extra],
                    capsys)[0] == 130
    kept, overridden, nominal = seen
    assert (kept.controller.allocator, kept.controller.dt, kept.seed, kept.substeps) == ("qp", 0.002, 9, 2)
    assert (overridden.controller.allocator, overridden.controller.dt, overridden.seed, overridden.substeps) == \
        ("closed-form", 0.001, 4, 1)
    assert nominal.nominal and nominal.controller.allocator == "qp"


def test_set_takes_aero_coefficients_too(capsys):
    code, out, err = _run(["trim", "--json", "--set", "lift_alpha=0.55", "--set", "mass=140000"], capsys)
    assert code == 0, err
    from trim import trim
    want = trim(NOMINAL_V, NOMINAL_H, params=VehicleParams(mass=140000.0), aero=AeroCoefficients(lift_alpha=0.55))
    assert json.loads(out)["alpha"] == want.alpha != trim(NOMINAL_V, NOMINAL_H).alpha
    code, _, err = _run(["trim", "--set", "lift_alpa=0.55"], capsys)
    assert code == 2 and "did you mean lift_alpha?" in err


def test_a_study_with_another_vehicle_trims_and_flies_that_vehicle(tmp_path, capsys):
    mass, lift = 1.1 * VehicleParams().mass, 0.58
    path = tmp_path / "heavy.toml"
    path.write_text(f"[vehicle]\nmass = {mass!r}\n[aero]\nlift_alpha = {lift!r}\n")
    code, out, err = _run(["trim", "--study", str(path), "--json", "--kappa", "0.2"], capsys)  # paper-case2's kappa
    assert code == 0, err
    point = json.loads(out)
    x, u = point["x"], point["u"]
    ref = reference_model.xdot(x, u, mass=mass, lift_slope=lift)  # the independent model at the changed constants
    assert max(abs(ref[0]), abs(ref[4]), abs(ref[3]) * NOMINAL_V) < 1e-6
    paper = reference_model.xdot(x, u)
    assert abs(paper[3]) * NOMINAL_V > 1e-3  # not the paper's vehicle's trim
    study = Study.load(path).replace(scenario={"duration": 1.0}, uncertainty={"nominal": True})
    result = study.simulate()
    h = result.runs[0].history
    assert h["alpha"][0] == point["alpha"] and abs(h["alpha"][-1] - point["alpha"]) < 1e-4
    assert result.options.params.mass == mass and result.options.aero.lift_alpha == lift


# ------------------------------------------------------------------ registries

def test_the_cli_choices_and_export_list_come_from_the_controller_registry():
    from hsv_casadi.cli import build_parser
    sub = build_parser()._subparsers._group_actions[0].choices
    choices = {c: next(a.choices for a in sub[c]._actions if a.dest == "controller") for c in
               ("simulate", "export-c", "export-fmu", "l1-check", "montecarlo")}
    assert tuple(choices["simulate"]) == registry.controller_names() == ("l1", "l1-scheduled", "baseline")
    assert tuple(choices["export-c"]) == registry.exportable_controller_names() == ("l1", "l1-scheduled")
    assert tuple(choices["l1-check"]) == tuple(choices["montecarlo"]) == registry.controller_names()


def test_l1_check_runs_each_controllers_own_check_and_refuses_one_without(capsys, monkeypatch):
    code, out, _ = _run(["l1-check", "--json"], capsys)
    assert code == 0 and json.loads(out)["condition_18_holds"]
    code, _, err = _run(["l1-check", "--controller", "baseline"], capsys)
    assert code == 2 and "no L1 check of its own" in err
    code, _, err = _run(["l1-check", "--controller", "l1", "--V-min", "4000"], capsys)
    assert code == 2 and "--V-min: not a setting of the l1 controller's check" in err
    calls = []
    def envelope_check(V_min=4500.0, V_max=5250.0, h_min=28000.0, h_max=60000.0, plot=None, settings=None,
                       params=None, aero=None, kind_settings=None):
        calls.append(dict(V_min=V_min, V_max=V_max, kind_settings=kind_settings))
        return {"document": {}, "lines": ["x"], "passed": False}

    monkeypatch.setattr("hsv_casadi.control.scheduled_check.envelope_check", envelope_check)
    code, _, _ = _run(["l1-check", "--controller", "l1-scheduled", "--V-max", "4600"], capsys)
    assert code == 1 and calls[0]["V_max"] == 4600.0 and calls[0]["V_min"] == 4500.0
    from hsv_casadi.control.scheduled import ScheduleSettings
    assert calls[0]["kind_settings"] == ScheduleSettings()


@pytest.fixture
def toy_controller():
    from . import toy_controller as toy
    registry.register_controller(toy.ENTRY)
    yield toy
    registry.unregister_controller("toy")


def test_a_toy_controller_and_a_toy_scenario_run_through_the_cli_a_campaign_and_l1_checks_refusal(
        toy_controller, tmp_path, capsys):
    # The toy scenario: one study file, nothing else.
    study = tmp_path / "toy-climb.toml"
    study.write_text('[scenario]\nname = "toy-climb"\ndescription = "a short climb"\nduration = 2.0\n'
                     '[scenario.reference]\ngamma_step_times = [0.5]\ngamma_step_sizes = [0.01]\n'
                     'V_step_times = []\nV_step_sizes = []\n[[scenario.runs]]\ninitial = 0.5\n'
                     '[controller]\nkind = "toy"\n[controller.kind_settings]\npitch_gain_factor = 0.25\n')
    flags = ["--seed", "2", "--no-plots", "--quiet"]  # uncertain: the adaptation has work to do
    code, _, err = _run(["simulate", "--study", str(study), *flags, "--out", str(tmp_path / "toy")], capsys)
    assert code == 0, err
    metrics = json.loads((tmp_path / "toy" / "metrics.json").read_text())
    assert metrics["controller"] == "toy" and metrics["scenario"] == "toy-climb"
    code, _, err = _run(["simulate", "--study", str(study), "--controller", "l1", *flags,
                         "--out", str(tmp_path / "l1")], capsys)
    assert code == 0, err
    toy_h, l1_h = _arrays(tmp_path / "toy"), _arrays(tmp_path / "l1")
    assert np.max(np.abs(toy_h["run0/delta_e"] - l1_h["run0/delta_e"])) > 1e-8  # the toy's own loops flew (same: 0)
    assert "[controller.kind_settings]\npitch_gain_factor = 0.25\n" in (tmp_path / "toy" / "study.toml").read_text()
    code, out, err = _run(["montecarlo", "--study", str(study), "--runs", "2", "--workers", "1", "--no-plots",
                           "--quiet", "--out", str(tmp_path / "mc")], capsys)
    assert code == 0, err
    from sims import campaign as mc
    campaign = mc.load_campaign(tmp_path / "mc" / "campaign.npz")
    assert campaign.spec.study.options.controller_kind == "toy" and campaign.spec.scenario == "toy-climb"
    assert (tmp_path / "mc" / "study.toml").read_text() == Study.load(study).to_toml()
    code, _, err = _run(["l1-check", "--study", str(study)], capsys)
    assert code == 2 and "--controller toy: this controller has no L1 check of its own" in err


def test_a_controller_entry_names_modules_only_so_listing_imports_no_controller():
    import subprocess
    import sys
    code = ("import sys; from hsv_casadi.core import registry; registry.controller_names(); "
            "print(any(m.startswith('hsv_casadi.control') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
    with pytest.raises(ValueError, match="registered already"):
        registry.register_controller(registry.ControllerEntry("l1", "x:y", "again"))


# ------------------------------------------------------------------ campaigns of a study

def test_a_campaign_of_a_custom_study_records_it_and_its_runs_reproduce(tmp_path, capsys):
    from sims import campaign as mc
    study = Study.default().replace(scenario={"name": "short", "duration": 1.0},
                                    controller={"allocator": "qp"}, vehicle={"nozzle_arm": 20.0})
    spec = mc.CampaignSpec(study=study, runs=2, seed=5)
    assert mc.CampaignSpec.from_dict(spec.to_dict()) == spec
    assert spec.options("seed", 6) == dataclasses.replace(study.options, seed=6)
    with pytest.raises(mc.CampaignError, match="set these in the study"):
        mc.CampaignSpec(study=study, allocator="qp")
    outcome = mc.study_campaign(study, tmp_path / "mc", runs=2, seed=5, workers=1, progress=False, plots=False)
    record = json.loads((tmp_path / "mc" / "runs" / "seed-00006.json").read_text())["record"]
    assert record["reproduce"] == "hsv simulate --study study.toml --seed 6"
    import os
    os.chdir(tmp_path / "mc")
    argv = record["reproduce"].split()[2:] + ["--no-plots", "--quiet", "--out", str(tmp_path / "again")]
    assert _run(["simulate", *argv], capsys)[0] == 0
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())["runs"][0]
    assert again["max_abs_gamma_error_deg"] == record["metrics"][0]["max_abs_gamma_error_deg"]
    assert again["allocator"] == "qp" and outcome.campaign.spec.study == study


def test_the_readme_study_reference_is_generated_from_the_dataclasses():
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"<!-- study-reference:start -->\n(.*?)<!-- study-reference:end -->", readme, re.S)
    assert block is not None and block.group(1) == reference_markdown()
    assert "`vehicle.mass`" in block.group(1) and "`controller.qp.elevator_rate_limit`" in block.group(1)


def test_a_study_with_a_sixth_uncertain_parameter_flies_campaigns_of_64_corners_and_exports(tmp_path, capsys):
    six = ["eps_CL_alpha", "eps_CD_alpha", "eps_CM_alpha", "eps_CM_q", "eps_CM_delta_e", "eps_CT"]
    path = tmp_path / "six.toml"
    path.write_text(f'[scenario]\nname = "six"\nduration = 0.2\n[uncertainty]\nparameters = {json.dumps(six)}\n')
    study = Study.load(path)
    assert study.options.uncertainty.parameters == tuple(six)
    assert study.options.uncertainty.bounds[5] == (0.9, 1.1)  # the registry's bounds of the new set
    code, _, err = _run(["simulate", "--study", str(path), "--corner", "63", "--no-plots", "--quiet",
                         "--out", str(tmp_path / "run")], capsys)
    assert code == 0, err
    header, first = (tmp_path / "run" / "uncertainty.csv").read_text().splitlines()[:2]
    assert header.split(",")[1:] == six and first.split(",")[1:] == ["1.255", "1.12", "1.15", "1.525", "1.075", "1.1"]
    code, _, err = _run(["simulate", "--study", str(path), "--corner", "64", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "[0, 63]" in err
    code, out, err = _run(["montecarlo", "--study", str(path), "--runs", "0", "--corners", "--workers", "1",
                           "--no-plots", "--quiet", "--json", "--out", str(tmp_path / "mc")], capsys)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["corner_runs"] == 64 and summary["ok"] == 64
    code, _, err = _run(["export-c", "--study", str(path), "--out", str(tmp_path / "c")], capsys)
    assert code == 0, err
    assert "#define HSV_NP 6" in (tmp_path / "c" / "hsv_api.h").read_text()
    manifest = json.loads((tmp_path / "c" / "hsv-export.json").read_text())
    assert manifest["study_sha256"] == study.sha256 and Study.from_text(manifest["study"]) == study


def test_the_slow_and_compiler_lists_name_only_tests_that_exist():
    """tests/slow_tests.txt and tests/compiler_tests.txt must not name a renamed or deleted test (it would
    silently join the fast subset, or the subset a machine without a compiler runs)."""
    import ast
    from pathlib import Path

    from .conftest import compiler_test_names, slow_test_names
    root = Path(__file__).resolve().parents[1]
    defined: dict = {}
    for name in sorted(slow_test_names() | compiler_test_names()):
        path, function = name.split("::")
        if path not in defined:
            tree = ast.parse((root / path).read_text())
            defined[path] = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert function in defined[path], name


def test_the_campaigns_study_file_is_written_once_and_another_studys_is_refused(tmp_path):
    """OUT/study.toml: written when absent, kept as it is when it already holds this study (a resumed campaign),
    refused when it holds another study or is a link (its runs would belong to another study)."""
    import os

    from sims import campaign as mc
    from sims.campaign.orchestrate import write_study_file

    study = Study.default().replace(scenario={"name": "short", "duration": 1.0})
    spec = mc.CampaignSpec(study=study, runs=1)
    out = tmp_path / "mc"
    out.mkdir()
    path = write_study_file(out, spec)
    assert path == out / "study.toml" and path.read_text() == study.to_toml()
    before = path.stat().st_mtime_ns, path.stat().st_ino
    assert write_study_file(out, spec) == path and (path.stat().st_mtime_ns, path.stat().st_ino) == before
    other = mc.CampaignSpec(study=study.replace(vehicle={"nozzle_arm": 20.0}), runs=1)
    with pytest.raises(mc.CampaignError, match=r"study\.toml holds another study \(or is not a plain file\)"):
        write_study_file(out, other)
    assert path.read_text() == study.to_toml()
    linked = tmp_path / "linked"
    linked.mkdir()
    os.symlink(path, linked / "study.toml")  # the same bytes, behind a link
    with pytest.raises(mc.CampaignError, match="holds another study"):
        write_study_file(linked, spec)
