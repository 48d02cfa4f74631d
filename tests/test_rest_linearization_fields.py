"""A not-representable rest linearization still says where the controller sits: ``c0`` is the controller state
(the controller's own initial state), ``cut_values`` one value per cut signal, and the parts never computed empty."""
import dataclasses

import numpy as np
import pytest

from hsv_casadi.control.controller import ControllerSettings
from hsv_casadi.control.design import pitch_loop
from hsv_casadi.control.loop_analysis import build, rest_linearization

CUTS = ("theta_c",)  # the elevator loop's held signal (the one internal signal a loop can be cut at)


@pytest.fixture(scope="module")
def high_trim():
    from trim import trim
    return trim(5090.28, 49000.0)


def test_a_projection_refused_by_the_initial_state_leaves_only_the_state_and_empty_parts(high_trim):
    """At 49 km the velocity loop's own initial omega_hat (4.051) is outside its bounds: initial_state refuses."""
    ctrl = build("l1", high_trim)
    rest = rest_linearization(ctrl, high_trim, CUTS)
    assert rest.status.startswith("not representable: projection active at the trim (initial velocity omega_hat")
    p = high_trim
    c_init = np.asarray(ctrl.init(p.x, p.u, float(p.kappa), float(p.V), float(p.gamma)), float).ravel()
    np.testing.assert_array_equal(rest.c0, c_init)
    assert rest.c0.shape == (ctrl.n_state,)
    assert rest.cut_values.shape == (0,) and rest.jacobian.shape == (0, 0) and rest.aux.shape == (0,)


def test_a_projection_active_at_rest_keeps_the_state_the_cut_values_and_the_jacobian(nominal_trim):
    """pitch omega bounds (0.5, 1.01): omega_0 = 1 sits in the projection's boundary layer, so the rest state is
    found but not representable; its fields are the rest state (n_state), the cut signal's value and the Jacobian."""
    p = pitch_loop()
    narrow = dataclasses.replace(p, bounds=dataclasses.replace(p.bounds, omega=(0.5, 1.01)))
    ctrl = build("l1", nominal_trim, settings=ControllerSettings(pitch=narrow))
    rest = rest_linearization(ctrl, nominal_trim, CUTS)
    assert rest.status == "not representable: projection active at the trim (pitch.omega_hat)"
    nc = ctrl.n_state
    assert rest.c0.shape == (nc,) and rest.cut_values.shape == (len(CUTS),)
    q = nominal_trim
    c_init = np.asarray(ctrl.init(q.x, q.u, float(q.kappa), float(q.V), float(q.gamma)), float).ravel()
    np.testing.assert_allclose(rest.c0, c_init, rtol=1e-9, atol=1e-12)  # at rest from its own initial state
    theta_trim = float(q.x[2] + q.x[3])  # alpha + gamma: the pitch command at rest is the trim attitude
    assert rest.cut_values[0] == pytest.approx(theta_trim, rel=1e-6)
    # rows [c_next; u; cut out], columns [c; x; cut in]
    assert rest.jacobian.shape == (nc + 3 + len(CUTS), nc + 7 + len(CUTS))
