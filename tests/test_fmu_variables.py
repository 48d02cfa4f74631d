"""The FMUs' variables as an importer sees them, checked without a build: the command inputs start at the commands
the run starts from (modelDescription.xml ``start``: an importer that never sets an input flies the trim hold the
parameters describe, not a command taken from another input), and the plant's outputs are what their names say."""
import xml.etree.ElementTree as ET

import pytest


def _starts(model):
    from hsv_casadi.export.fmu import model_description

    root = ET.fromstring(model_description(model, "{00000000-0000-0000-0000-000000000000}", 1.0, 1e-3))
    return {v.get("name"): (v.get("causality"), float(v.find("Real").get("start")))
            for v in root.iter("ScalarVariable") if v.find("Real").get("start") is not None}


@pytest.mark.parametrize("which", ["controller_fmu", "closed_loop_fmu"])
def test_the_command_inputs_start_at_the_initial_speed_flight_path_and_nozzle_share_commands(case2_trim, which):
    """paper-case2's start, as ``hsv export-fmu`` passes it: kappa0 = 0.2, V0 = 4590.28 m/s, gamma0 = 0 (kappa0 and
    gamma0 differ, so a command in the wrong input shows)."""
    import hsv_casadi.export.fmu as fmu
    from sims.scenarios import SimulationOptions, controller_for

    ctrl = controller_for(case2_trim, SimulationOptions())
    kappa0, V0, gamma0 = 0.2, case2_trim.V, 0.0
    starts = _starts(getattr(fmu, which)(SimulationOptions(), case2_trim, ctrl, kappa0, V0, gamma0))
    assert starts["V_cmd"] == ("input", V0) and starts["V_cmd_0"] == ("parameter", V0)
    assert starts["gamma_cmd"] == ("input", gamma0) and starts["gamma_cmd_0"] == ("parameter", gamma0)
    assert starts["kappa_cmd"] == ("input", kappa0) and starts["kappa_0"] == ("parameter", kappa0)


def test_the_plant_fmus_outputs_are_its_state_the_pitch_angle_dynamic_pressure_and_thrust(case2_trim):
    """hsv_plant's step, evaluated directly (no build): y = the state, theta = alpha + gamma, q_bar = rho V^2 / 2 and
    T = q_bar S C_T(beta), on a state off the trim (gamma = 2 deg, throttle on the rich branch), the independent model
    giving the thrust."""
    import math

    import casadi as ca
    import numpy as np

    from hsv_casadi.export.fmu import plant_fmu
    from sims.scenarios import SimulationOptions
    from tests.reference_model import thrust as reference_thrust

    model = plant_fmu(SimulationOptions(), case2_trim)
    names = [v.name for v in model.outputs]
    x = np.array([4700.0, 34000.0, 0.03, math.radians(2.0), 0.01, 1.2, 0.1])
    v = np.concatenate([np.ones(len(model.parameters) - len(x)), x, case2_trim.u])  # multipliers, x_0, then inputs
    _, y = model.step(x, v)
    out = dict(zip(names, np.asarray(y).ravel()))
    assert [out[n] for n in ("V", "h", "alpha", "gamma", "q", "beta", "beta_dot")] == list(x)
    assert out["theta"] == x[2] + x[3]
    assert out["dynamic_pressure"] == pytest.approx(0.5 * 1.2266 * math.exp(-x[1] / 7315.2) * x[0] ** 2, rel=1e-12)
    assert out["thrust"] == pytest.approx(reference_thrust(list(x)), rel=1e-12)
    assert ca.DM(y).numel() == len(names)


def test_the_multipliers_are_described_as_table_1s_or_as_the_registrys_beyond_it(case2_trim):
    """Each multiplier input of the FMUs says where it comes from: the paper's five as Table 1 uncertainty
    multipliers, one from the registry beyond the paper with its own description."""
    import dataclasses

    from hsv_casadi.core.uncertain import PAPER_PARAMETERS
    from hsv_casadi.export.fmu import model_description, plant_fmu
    from sims.scenarios import SimulationOptions

    from sims.uncertainty import UncertaintySettings

    options = dataclasses.replace(SimulationOptions(),
                                  uncertainty=UncertaintySettings(parameters=PAPER_PARAMETERS + ("eps_mass",)))
    root = ET.fromstring(model_description(plant_fmu(options, case2_trim), "{00000000-0000-0000-0000-000000000000}",
                                           1.0, 1e-3))
    described = {v.get("name"): v.get("description") for v in root.iter("ScalarVariable")}
    for name in PAPER_PARAMETERS:
        assert described[name] == "Table 1 uncertainty multiplier (1 = nominal)", name
    assert described["eps_mass"] == "vehicle mass multiplier (1 = nominal; beyond the paper's Table 1)"
