"""The registry of uncertain parameters (core/uncertain.py): the paper's five of Table 1 as before, and a
larger set (the paper's five + eps_CT, a thrust-coefficient multiplier beyond the paper) whose every size
follows from the set: the model's p, the corners, the realizations, the closed loop, the exported C."""
import dataclasses
import math
import subprocess

import numpy as np
import pytest

from hsv_casadi.core.errors import InputRangeError
from hsv_casadi.core.model import vehicle_model
from hsv_casadi.core.params import UNCERTAINTY_BOUNDS, UNCERTAINTY_NAMES
from hsv_casadi.core.plant_step import plant_step_function
from hsv_casadi.core.uncertain import (MODEL_TERMS, PAPER_PARAMETERS, UNCERTAIN_PARAMETERS, check_parameter_set,
                                       parameter_bounds)
from sims import SCENARIOS, SimulationOptions, simulate_scenario
from sims.uncertainty import UncertaintySettings, corners, sample_uncertainty
from tests import reference_model as ref
from tests.ctools import require

SIX = PAPER_PARAMETERS + ("eps_CT",)
#: Table 1 of the paper, written out: 3-sigma bounds of the five multipliers in the order of eq. (42).
TABLE_1 = {"eps_CL_alpha": (0.745, 1.255), "eps_CD_alpha": (0.88, 1.12), "eps_CM_alpha": (0.85, 1.15),
           "eps_CM_q": (0.475, 1.525), "eps_CM_delta_e": (0.925, 1.075)}
#: A flight-like point: V, h, alpha, gamma, q, beta, beta_dot and beta_c, delta_e, phi.
X = [4590.28, 33528.0, 0.031, 0.004, 0.002, 0.18, 0.01]
U = [0.2, -0.02, 0.05]
SHORT = dataclasses.replace(SCENARIOS["paper-case2"], duration=2.0)


def test_the_registry_holds_table_1_in_the_order_of_eq_42():
    assert PAPER_PARAMETERS == tuple(TABLE_1)
    assert {n: UNCERTAIN_PARAMETERS[n].bounds for n in PAPER_PARAMETERS} == TABLE_1
    assert UNCERTAINTY_NAMES == tuple(TABLE_1) and UNCERTAINTY_BOUNDS == tuple(TABLE_1.values())  # the old names
    assert parameter_bounds(PAPER_PARAMETERS) == tuple(TABLE_1.values())
    assert tuple(UNCERTAIN_PARAMETERS)[:5] == PAPER_PARAMETERS
    assert {"eps_CT", "eps_mass"} <= set(UNCERTAIN_PARAMETERS)
    terms = [q.term for q in UNCERTAIN_PARAMETERS.values()]
    assert len(set(terms)) == len(terms) and set(terms) <= set(MODEL_TERMS)  # one multiplier per model term
    for q in UNCERTAIN_PARAMETERS.values():
        lo, hi = q.bounds
        assert lo < 1.0 < hi and abs(0.5 * (lo + hi) - 1.0) < 1e-12, q.name  # what UncertaintySettings requires
        assert q.source and q.description
    assert "assumption" in UNCERTAIN_PARAMETERS["eps_CT"].source and "assumption" in UNCERTAIN_PARAMETERS["eps_mass"].source


def test_an_unknown_name_is_refused_with_the_nearest_valid_one():
    with pytest.raises(InputRangeError, match=r"unknown uncertain parameter 'eps_CL'; did you mean eps_CL_alpha\? "
                                              r"valid: eps_CL_alpha, ") as err:
        check_parameter_set(["eps_CL"])
    assert "\n" not in str(err.value)
    with pytest.raises(InputRangeError, match="did you mean eps_mass"):
        UncertaintySettings(parameters=("eps_CL_alpha", "eps_mas"))
    with pytest.raises(InputRangeError, match="twice"):
        check_parameter_set(("eps_CT", "eps_CT"))
    with pytest.raises(InputRangeError, match="empty"):
        check_parameter_set(())
    with pytest.raises(InputRangeError, match="did you mean eps_CT"):
        vehicle_model(parameters=("eps_Ct",))
    assert check_parameter_set(["eps_CT", "eps_mass"]) == ("eps_CT", "eps_mass")


def test_bounds_follow_the_set_and_a_given_bounds_tuple_is_checked_against_it():
    six = UncertaintySettings(parameters=SIX)
    assert six.bounds == tuple(TABLE_1.values()) + ((0.9, 1.1),)
    assert six.n_parameters == 6 and six.sigma.shape == (6,)
    assert UncertaintySettings(bounds=((0.8, 1.2),), parameters=("eps_mass",)).bounds == ((0.8, 1.2),)
    with pytest.raises(InputRangeError, match="bounds must have 6 pairs, one per eps_CL_alpha, .*eps_CT; got 5"):
        UncertaintySettings(bounds=tuple(TABLE_1.values()), parameters=SIX)
    assert UncertaintySettings() == UncertaintySettings(bounds=tuple(TABLE_1.values()), parameters=PAPER_PARAMETERS)


def test_six_parameters_give_64_corners_in_product_order():
    c5, c6 = corners(UncertaintySettings()), corners(UncertaintySettings(parameters=SIX))
    assert c5.shape == (32, 5) and c6.shape == (64, 6) and len({tuple(r) for r in c6}) == 64
    # itertools.product order, the first multiplier slowest: the last one (eps_CT) alternates lo, hi.
    np.testing.assert_array_equal(c6[0::2, :5], c5)
    np.testing.assert_array_equal(c6[1::2, :5], c5)
    assert set(c6[0::2, 5]) == {0.9} and set(c6[1::2, 5]) == {1.1}
    k = 0b100101  # corner K: bit (n - 1 - j) of K picks hi for multiplier j
    want = [TABLE_1[n][(k >> (5 - j)) & 1] for j, n in enumerate(PAPER_PARAMETERS)] + [1.1]
    np.testing.assert_array_equal(c6[k], want)


def test_the_corner_range_follows_the_set():
    assert SimulationOptions(uncertainty_corner=63, uncertainty=UncertaintySettings(parameters=SIX))
    with pytest.raises(InputRangeError, match=r"uncertainty_corner must be an integer in \[0, 63\], got 64"):
        SimulationOptions(uncertainty_corner=64, uncertainty=UncertaintySettings(parameters=SIX))
    with pytest.raises(InputRangeError, match=r"\[0, 31\], got 32"):
        SimulationOptions(uncertainty_corner=32)
    with pytest.raises(InputRangeError, match=r"\[0, 3\], got 4"):
        SimulationOptions(uncertainty_corner=4, uncertainty=UncertaintySettings(parameters=("eps_CT", "eps_mass")))


def test_a_six_parameter_realization_has_six_columns_within_their_bounds():
    """Design: the draws of a seed are a (n, 2, len(set)) array, so the paper's five keep their bits exactly and
    a set of six is another realization of the same process (its first five columns are not the paper's)."""
    six = UncertaintySettings(parameters=SIX)
    t, v6 = sample_uncertainty(200.0, 0.1, 3, six)
    _, v5 = sample_uncertainty(200.0, 0.1, 3)
    _, v5_named = sample_uncertainty(200.0, 0.1, 3, UncertaintySettings(parameters=PAPER_PARAMETERS))
    assert v6.shape == (t.size, 6) and v5.shape == (t.size, 5)
    np.testing.assert_array_equal(v5_named, v5)
    assert np.all(v6 >= six.lower) and np.all(v6 <= six.upper)
    assert np.all(np.ptp(v6, axis=0) > 0) and np.ptp(v6[:, 5]) > 0.05  # eps_CT wanders within its +-10 %
    assert not np.array_equal(v6[:, :5], v5)  # another realization, as documented
    # Every column is the same process scaled to its own bounds: their spreads follow the sigmas.
    z = (v6 - 1.0) / six.sigma
    assert np.all(np.abs(z) <= 3.0 + 1e-9)


def test_eps_CT_multiplies_the_thrust_and_nothing_else():
    m6 = vehicle_model(parameters=SIX)
    assert m6.n_parameters == 6 and m6.dynamics.size1_in(2) == 6 and m6.parameters == SIX
    nominal = vehicle_model().forces(x=X, u=U, p=[1.0] * 5)
    up = m6.forces(x=X, u=U, p=[1.0] * 5 + [1.1])
    # Oracle: the independent plain-Python model of tests/reference_model.py.
    assert float(nominal["thrust"]) == pytest.approx(ref.thrust(X), rel=1e-14)
    assert float(up["thrust"]) == pytest.approx(1.1 * ref.thrust(X), rel=1e-15)
    for name in ("lift", "drag", "dynamic_pressure"):
        assert float(up[name]) == float(nominal[name]), name
    # The nozzle moment is thrust x arm x sin(phi): 1.1 x its nominal share of the control moment.
    dM0 = float(nominal["control_moment"])
    elevator_share = dM0 - ref.thrust(X) * ref.l_nozzle * math.sin(U[2])
    assert float(up["control_moment"]) == pytest.approx(elevator_share + 1.1 * ref.thrust(X) * ref.l_nozzle * math.sin(U[2]),
                                                        rel=1e-12)
    # eps_CT = 1 is the paper's model bit for bit, whatever the other multipliers.
    p5 = [1.1, 0.9, 1.05, 0.7, 1.02]
    np.testing.assert_array_equal(np.asarray(m6.dynamics(X, U, p5 + [1.0])), np.asarray(vehicle_model().dynamics(X, U, p5)))


def test_multipliers_go_by_name_not_by_position():
    p5 = [1.1, 0.9, 1.05, 0.7, 1.02]
    reversed_set = tuple(reversed(PAPER_PARAMETERS))
    a = np.asarray(vehicle_model().dynamics(X, U, p5)).ravel()
    b = np.asarray(vehicle_model(parameters=reversed_set).dynamics(X, U, p5[::-1])).ravel()
    np.testing.assert_array_equal(a, b)
    assert ref.xdot(X, U, p5) == pytest.approx(a.tolist(), rel=1e-9, abs=1e-12)
    # A set without a multiplier leaves its term at 1: only eps_CM_q given.
    only_q = np.asarray(vehicle_model(parameters=("eps_CM_q",)).dynamics(X, U, [0.7])).ravel()
    assert ref.xdot(X, U, (1, 1, 1, 0.7, 1)) == pytest.approx(only_q.tolist(), rel=1e-9, abs=1e-12)


def test_eps_mass_divides_the_accelerations():
    m = vehicle_model(parameters=("eps_mass",))
    f = m.forces(x=X, u=U, p=[1.05])
    V, h, alpha, gamma = X[:4]
    r = h + ref.RE
    V_dot = (float(f["thrust"]) * math.cos(alpha + U[2]) - float(f["drag"])) / (1.05 * ref.m) - ref.mu * math.sin(gamma) / r**2
    got = np.asarray(m.dynamics(X, U, [1.05])).ravel()
    assert got[0] == pytest.approx(V_dot, rel=1e-9)
    assert got[4] == float(np.asarray(vehicle_model().dynamics(X, U, [1.0] * 5))[4, 0])  # q_dot: inertia unscaled


def _run(parameters, corner, backend="compiled", seed=1):
    options = SimulationOptions(seed=seed, uncertainty_corner=corner, backend=backend,
                                uncertainty=UncertaintySettings(parameters=parameters))
    return simulate_scenario(SHORT, options, progress=False)


def test_a_six_parameter_corner_run_flies_with_its_thrust_multiplier(tmp_path):
    from sims.scenarios import save_results
    paper = _run(PAPER_PARAMETERS, 3)
    hi, lo = _run(SIX, 2 * 3 + 1), _run(SIX, 2 * 3)  # the paper's corner 3 with eps_CT = 1.1, 0.9
    h5, h6, h6lo = (r.runs[0].history for r in (paper, hi, lo))
    assert hi.runs[0].diverged is None and h6["t"].size == h5["t"].size == 40
    assert hi.uncertainty.shape[1] == 6 and np.all(hi.uncertainty[:, 5] == 1.1)
    for j in range(5):  # the same multipliers as the paper's corner 3, logged under the same keys
        np.testing.assert_array_equal(h6[f"p{j}"], h5[f"p{j}"])
    assert np.all(h6["p5"] == 1.1) and "p5" not in h5
    # Sample 0: the same state and command, so the thrust is exactly the multiplier times the paper's.
    assert h6["thrust"][0] == pytest.approx(1.1 * h5["thrust"][0], rel=1e-15)
    assert h6lo["thrust"][0] == pytest.approx(0.9 * h5["thrust"][0], rel=1e-15)
    assert np.all(h6["thrust"][1:] != h5["thrust"][1:])
    assert h6["V"][-1] > h5["V"][-1] > h6lo["V"][-1]  # more thrust, faster
    paths = save_results(hi, tmp_path)
    header = paths["uncertainty"].read_text().splitlines()[0]
    assert header == "t_s," + ",".join(SIX)
    assert "run0/p5" in np.load(paths["histories"]).files


def test_compiled_and_vm_backends_agree_for_six_parameters():
    a, b = _run(SIX, None, "compiled", seed=4), _run(SIX, None, "vm", seed=4)
    assert np.ptp(a.runs[0].history["p5"]) > 0  # a random realization of eps_CT
    for k, va in a.runs[0].history.items():
        vb = b.runs[0].history[k]
        scale = np.maximum(np.abs(vb), 1e-12 * max(1.0, np.abs(vb).max()))
        assert np.all(np.abs(va - vb) <= 1e-9 * scale), k


def test_export_c_with_six_parameters_compiles_and_steps_like_python(tmp_path):
    from hsv_casadi.export.c_library import export_c
    from tests.test_export import build, compile_harness, run_harness
    require("gcc", "make")
    out = tmp_path / "lib"
    export_c(out, parameters=SIX)
    header = (out / "hsv_api.h").read_text()
    assert "#define HSV_NP 6\n" in header and "p[6] = uncertainty multipliers (" + ", ".join(SIX) + ")" in header
    assert "const double p[HSV_NP] = {1.0, 1.0, 1.0, 1.0, 1.0, 1.0};" in (out / "main.c").read_text()
    build(out)
    rng = np.random.default_rng(11)
    bounds = parameter_bounds(SIX)
    calls = []
    for _ in range(40):
        x = [rng.uniform(2000, 7000), rng.uniform(2e4, 6e4), rng.uniform(-0.1, 0.2), rng.uniform(-0.05, 0.05),
             rng.uniform(-0.1, 0.1), rng.uniform(0.0, 2.0), rng.uniform(-1, 1)]
        u = [rng.uniform(0, 2), rng.uniform(-0.3, 0.3), rng.uniform(-0.25, 0.25)]
        p = [rng.uniform(lo, hi) for lo, hi in bounds]
        calls += [("dynamics", x + u + p), ("step", x + u + p)]
    rows = run_harness(compile_harness(out, tmp_path / "harness"), calls)
    model = vehicle_model(parameters=SIX)
    step = plant_step_function(model.params, model.aero, 1e-3, 1, SIX)
    for (name, a), c in zip(calls, rows):
        f = model.dynamics if name == "dynamics" else step
        py = np.asarray(f(a[:7], a[7:10], a[10:]), dtype=float).ravel()
        assert np.array_equal(np.array(c), py), (name, np.array(c) - py)  # bit for bit
    # The same inputs with eps_CT = 1 give the paper's plant: the sixth multiplier really is read.
    assert any(r[1] != s[1] for r, s in zip(rows, run_harness(compile_harness(out, tmp_path / "h2"),
                                                               [(n, a[:15] + [1.0]) for n, a in calls])))


def test_the_cli_derives_the_uncertainty_count_and_the_corner_range():
    res = subprocess.run(["hsv", "trim", "--uncertainty", "1", "1", "1"], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "hsv trim: error: --uncertainty expects 5 multipliers (" + ", ".join(PAPER_PARAMETERS) + "), got 3"]
    helptext = subprocess.run(["hsv", "simulate", "--help"], capture_output=True, text=True).stdout
    assert "[0, 2^n - 1] = [0, 31]" in " ".join(helptext.split())


def test_a_campaign_counts_the_corners_of_its_parameter_set():
    import sims.campaign as mc
    spec = mc.CampaignSpec(runs=1, corners=True, duration=1.0)
    assert spec.n_corners == 32 == mc.N_CORNERS and spec.n_runs == 33
    assert spec.run_ids()[-1] == "corner-31" and spec.run_ids()[8] == "corner-07"
    assert mc.parse_run_id("corner-63", 64) == ("corner", 63)
    with pytest.raises(mc.CampaignError, match=r"corner-<0\.\.63>"):
        mc.parse_run_id("corner-64", 64)


def test_the_numpy_reference_steps_like_the_generated_closed_loop_for_every_registry_entry():
    """The independent NumPy closed loop (hsv_casadi/bench/numpy_reference.py) with all seven multipliers, in a
    shuffled order, against closed_loop_function for the same set: every multiplier moves the step."""
    from hsv_casadi.bench.numpy_reference import NumpyClosedLoop, nominal_flight_setup
    from hsv_casadi.control.closed_loop_function import closed_loop_function
    every = ("eps_mass", "eps_CM_q", "eps_CT", "eps_CL_alpha", "eps_CM_delta_e", "eps_CD_alpha", "eps_CM_alpha")
    ctrl, X0, W, _ = nominal_flight_setup(0.01)
    f, loop = closed_loop_function(ctrl, 1, every), NumpyClosedLoop(ctrl, 1, every)
    rng = np.random.default_rng(5)
    X = X0 * (1 + 0.02 * rng.standard_normal(X0.size))
    w = np.r_[W[0, :3], [rng.uniform(*UNCERTAIN_PARAMETERS[n].bounds) for n in every]]
    base = np.asarray(f(X, w)[0]).ravel()
    np.testing.assert_allclose(loop.step(X, w), base, rtol=1e-13, atol=1e-16)
    for i in range(3, w.size):
        w2 = w.copy()
        w2[i] *= 1.03
        got = np.asarray(f(X, w2)[0]).ravel()
        assert np.max(np.abs(got[:7] - base[:7]) / np.maximum(np.abs(base[:7]), 1e-300)) > 1e-12, every[i - 3]
        np.testing.assert_allclose(loop.step(X, w2), got, rtol=1e-13, atol=1e-16)


def test_export_fmu_names_the_multipliers_of_the_set(tmp_path):
    import zipfile
    from hsv_casadi.export.fmu import export_fmus
    require("gcc")
    options = SimulationOptions(seed=2, uncertainty=UncertaintySettings(parameters=SIX))
    export_fmus(tmp_path, dataclasses.replace(SHORT, duration=0.1), options)
    header = (tmp_path / "paper-case2_inputs.csv").read_text().splitlines()[0]
    assert header == "time,V_cmd,gamma_cmd,kappa_cmd," + ",".join(SIX)
    for fmu, causality in (("hsv_plant", "parameter"), ("hsv_closed_loop", "input")):
        xml = zipfile.ZipFile(tmp_path / f"{fmu}.fmu").read("modelDescription.xml").decode()
        assert xml.count('name="eps_') == 6 and 'name="eps_CT"' in xml, fmu
        assert f'name="eps_CT" valueReference' in xml and f'causality="{causality}"' in xml


def test_trim_with_eps_CT_is_the_paper_trim_with_the_throttle_divided_by_it():
    """On the lean branch C_T = 0.02576 beta, so 1.1 C_T(beta') = C_T(beta) at beta' = beta / 1.1 and every other
    unknown is the paper set's trim (eq. (5) written out; the trim equations are otherwise the same)."""
    from trim import trim
    c5, c6 = corners(UncertaintySettings()), corners(UncertaintySettings(parameters=SIX))
    a = trim(4590.28, 33528.0, 0.0, 0.2, uncertainty=c5[3])
    b = trim(4590.28, 33528.0, 0.0, 0.2, uncertainty=c6[7], parameters=SIX)
    assert c6[7][5] == 1.1 and a.beta < 1 and b.p == tuple(c6[7])
    assert b.beta == pytest.approx(a.beta / 1.1, rel=1e-9)
    for k in ("alpha", "delta_e", "phi", "thrust", "lift", "drag"):
        assert getattr(b, k) == pytest.approx(getattr(a, k), rel=1e-9), k
    with pytest.raises(InputRangeError, match="uncertainty"):
        trim(4590.28, 33528.0, 0.0, 0.2, uncertainty=c5[3], parameters=SIX)


def test_a_six_parameter_run_can_start_from_its_own_trim():
    options = SimulationOptions(uncertainty_corner=7, start="uncertain-trim",
                                uncertainty=UncertaintySettings(parameters=SIX))
    h = simulate_scenario(SHORT, options, progress=False).runs[0].history
    paper = simulate_scenario(SHORT, dataclasses.replace(options, uncertainty=UncertaintySettings(),
                                                         uncertainty_corner=3), progress=False).runs[0].history
    assert h["beta"][0] == pytest.approx(paper["beta"][0] / 1.1, rel=1e-9)  # trimmed with the thrust multiplier
    assert np.max(np.abs(h["V"] - h["V"][0])) < 1.0 and np.max(np.abs(h["q"])) < 1e-3  # and it stays there


def test_n_sigma_and_the_correlation_time_are_any_positive_number():
    """Both are > 0 and nothing more: half a sigma and a half-second correlation are studies too; 0 is refused
    by name (an infinite correlation time is the constant realization)."""
    from hsv_casadi.core.errors import InputRangeError
    from sims.uncertainty import UncertaintySettings

    assert UncertaintySettings(n_sigma=0.5, correlation_time=0.5).n_sigma == 0.5
    assert UncertaintySettings(correlation_time=math.inf).correlation_time == math.inf
    for field in ("n_sigma", "correlation_time"):
        with pytest.raises(InputRangeError, match=field):
            UncertaintySettings(**{field: 0.0})
