"""Contracts the last drawn mutants of seed 23 found untested: the divergence envelope in alpha, two uncertain
parameters on one term, the FMU's state sizes, the unit and source of the baseline's settings."""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError


@pytest.mark.parametrize("alpha", [-0.61, 0.61])
def test_a_state_outside_the_alpha_envelope_stops_the_run_at_once(nominal_trim, alpha):
    """|alpha| <= 0.6 rad is the model's envelope (DIVERGENCE_LIMITS): a run started at 0.61 rad stops at its first
    step and names alpha, on both backends."""
    from hsv_casadi.control.controller import build_controller
    from sims import SimulationDiverged, run_closed_loop

    point = nominal_trim
    ctrl = build_controller()
    x = np.array(point.x, float)
    X0 = np.r_[x, ctrl.initial_state(point.x, point.u, 0.0, point.V, 0.0)]
    X0[2] = alpha

    def exogenous(a, b):
        return np.tile(np.r_[point.V, 0.0, 0.0, np.ones(5)][:, None], (1, b - a))

    for backend in ("compiled", "vm"):
        with pytest.raises(SimulationDiverged, match=r"t = 0\.001\d* s.*alpha"):
            run_closed_loop(ctrl, X0, exogenous, 20, chunk=20, log_every=10, backend=backend)


def test_two_uncertain_parameters_on_one_term_are_refused_by_name(monkeypatch):
    """A parameter added to the registry on a term another one already multiplies (the model keeps one multiplier
    per term, so one of the two would be silently dropped) is refused when a set names both."""
    from hsv_casadi.core import uncertain

    lift = uncertain.UNCERTAIN_PARAMETERS["eps_CL_alpha"]
    twin = dataclasses.replace(lift, name="eps_CL_twin")
    monkeypatch.setitem(uncertain.UNCERTAIN_PARAMETERS, "eps_CL_twin", twin)
    assert uncertain.check_parameter_set(("eps_CL_twin", "eps_CD_alpha")) == ("eps_CL_twin", "eps_CD_alpha")
    with pytest.raises(InputRangeError, match=r"^uncertain parameters eps_CL_alpha and eps_CL_twin both multiply C_L$"):
        uncertain.check_parameter_set(("eps_CL_alpha", "eps_CD_alpha", "eps_CL_twin"))


def test_every_fmu_steps_the_state_its_init_makes(nominal_trim):
    """FmuModel's contract: init q -> s0 and step (s, v) -> (s_next, y) on one state vector (the wrapper's HSV_NS
    is the step's state input), for the plant, the controller and the closed loop."""
    from hsv_casadi.export.fmu import closed_loop_fmu, controller_fmu, plant_fmu
    from sims.scenarios import SimulationOptions, controller_for

    options = SimulationOptions()
    ctrl = controller_for(nominal_trim, options)
    V0, gamma0 = nominal_trim.V, 0.0
    models = [plant_fmu(options, nominal_trim), controller_fmu(options, nominal_trim, ctrl, 0.0, V0, gamma0),
              closed_loop_fmu(options, nominal_trim, ctrl, 0.0, V0, gamma0)]
    for m in models:
        n = m.init.size1_out(0)
        assert m.step.size1_in(0) == m.step.size1_out(0) == n, m.identifier
        assert m.init.size1_in(0) == len(m.parameters) and m.step.size1_in(1) == len(m.parameters) + len(m.inputs)
        assert m.step.size1_out(1) == len(m.outputs), m.identifier


def test_every_setting_states_its_unit_before_its_source():
    """sourced(value, unit, source): a unit is a product of SI symbols with powers, over at most one '/'
    ('1/s', 'kg m^2', 'N m/rad', '-'), the source a sentence; the study reference and the README print them in
    that order.  Checked on every sourced dataclass of the four packages."""
    import re

    from hsv_casadi.control.baseline import BaselineSettings

    symbol = r"(?:m|s|kg|N|rad|Pa|K|W|J|g|deg)(?:\^-?\d+)?"
    unit_form = re.compile(rf"^(?:-|(?:1|{symbol}(?: {symbol})*)(?:/{symbol}(?: {symbol})*)?)$")
    from tests.project_classes import project_dataclasses

    classes = {n: c for n, c in project_dataclasses().items()
               if any("unit" in f.metadata for f in dataclasses.fields(c))}
    assert {"hsv_casadi.core.params.VehicleParams", "hsv_casadi.core.params.AeroCoefficients",
            "allocation.closed_form.AllocationGuards", "hsv_casadi.control.scheduled.ScheduleSettings",
            "sims.uncertainty.UncertaintySettings"} <= set(classes)
    for name, cls in classes.items():
        for f in dataclasses.fields(cls):
            if "unit" in f.metadata:
                unit, source = f.metadata["unit"], f.metadata["source"]
                assert unit_form.match(unit), (name, f.name, unit)
                assert len(source) > len(unit) and " " in source.strip(), (name, f.name, source)
    pole = next(f for f in dataclasses.fields(BaselineSettings) if f.name == "pitch_integrator_pole")
    assert pole.metadata["unit"] == "1/s"


def test_a_move_that_fails_for_another_reason_than_another_filesystem_is_not_turned_into_a_copy(tmp_path, monkeypatch):
    """_move_file copies only across filesystems (EXDEV); any other failure of the rename is raised as it is."""
    import errno
    import os

    from hsv_casadi.core import output_folder

    src, dst = tmp_path / "stage.txt", tmp_path / "out.txt"
    src.write_text("new")
    dst.write_text("old")
    real = os.replace

    def rename_of_src_fails_with(code):
        def replace(a, b, *args, **kwargs):
            if os.fspath(a) == os.fspath(src):
                raise OSError(code, os.strerror(code), os.fspath(a))
            return real(a, b, *args, **kwargs)
        return replace

    monkeypatch.setattr(os, "replace", rename_of_src_fails_with(errno.EACCES))
    with pytest.raises(PermissionError):
        output_folder._move_file(src, dst)
    assert dst.read_text() == "old" and src.read_text() == "new"
    monkeypatch.setattr(os, "replace", rename_of_src_fails_with(errno.EXDEV))
    output_folder._move_file(src, dst)  # across filesystems: copied in beside it, then renamed
    assert dst.read_text() == "new"


def test_a_clash_found_at_commit_names_the_output_as_the_user_gave_it(tmp_path, monkeypatch):
    """The commit checks the target again (a file may have appeared meanwhile): a refusal then names --out as typed
    (a relative path stays relative), like the same refusal before the work."""
    from hsv_casadi.core.output_file import OutputTargetError
    from hsv_casadi.core.output_folder import open_output

    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    with open_output("out", ["a.txt"]) as stage:
        (stage.path / "a.txt").write_text("ours")
        (tmp_path / "out" / "a.txt").write_text("the user's, written during the export")
        with pytest.raises(OutputTargetError) as err:
            stage.commit({})
    assert str(err.value).startswith("--out out: folder is not empty and is not an hsv export or output")
    assert (tmp_path / "out" / "a.txt").read_text() == "the user's, written during the export"


def test_a_run_record_of_numpy_numbers_becomes_plain_json():
    """The run records hold NumPy integers, floats and bools (sample counts, metrics, flags): _jsonable makes them the
    Python int, float and bool JSON writes, at any depth, keys as text."""
    import json

    from sims.campaign.run import _jsonable

    record = {"n": np.int64(3), "m": [np.float32(0.5), np.bool_(True), (np.int16(-2), np.uint8(7))], 4: {"x": 1.5}}
    plain = _jsonable(record)
    assert plain == {"n": 3, "m": [0.5, True, [-2, 7]], "4": {"x": 1.5}}
    assert [type(v) for v in (plain["n"], plain["m"][0], plain["m"][1], plain["m"][2][0])] == [int, float, bool, int]
    assert json.loads(json.dumps(plain)) == plain


def test_an_exact_allocation_result_is_an_object_compared_by_identity():
    """Its fields are arrays (no single truth value): results are hashable and compare by identity, never by
    element-wise array comparison."""
    from allocation.qp import QPAllocatorSettings, exact_allocation
    from hsv_casadi.core.params import VehicleParams

    args = (np.array([1e5, -2e5]), 0.3, 4e4, 2e5, 0.0, 0.0, 0.01, VehicleParams(), QPAllocatorSettings())
    a, b = exact_allocation(*args), exact_allocation(*args)
    assert a == a and a != b and len({a, b}) == 2
    np.testing.assert_array_equal(a.delta_e, b.delta_e)


def test_hsv_linearize_names_the_point_it_linearized_at(capsys):
    from hsv_casadi.cli.main import main

    assert main(["linearize"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == "Linearization at V = 4590.28 m/s, h = 33528 m, gamma = 0 deg, mode kappa, kappa = 0"


def test_allow_long_is_a_switch_of_hsv_montecarlo():
    from hsv_casadi.cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args(["montecarlo", "--allow-long"]).allow_long is True
    assert parser.parse_args(["montecarlo"]).allow_long is False


def test_an_output_folder_below_a_file_is_named_as_such(tmp_path):
    from hsv_casadi.core.errors import OutputLocationError
    from hsv_casadi.core.validation import check_output_dir

    (tmp_path / "notes.txt").write_text("a file")
    with pytest.raises(OutputLocationError, match=r"^--out .*notes\.txt/run: .*notes\.txt is a file, not a folder$"):
        check_output_dir(tmp_path / "notes.txt" / "run")


def test_a_zip_of_another_format_is_not_loaded_as_a_campaign(tmp_path):
    import json

    from sims import campaign as mc

    path = tmp_path / "other.npz"
    np.savez(path, meta_json=np.frombuffer(json.dumps({"format": "someone-else/3"}).encode(), dtype=np.uint8))
    with pytest.raises(mc.CampaignError, match=r"is not a campaign file \(format 'someone-else/3', expected "
                                               r"'hsv-montecarlo/1'\)$"):
        mc.load_campaign(path)
