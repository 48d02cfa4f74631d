"""The flight-path condition (18) of ``l1-check``: ||G_gamma||_L1 with G_gamma(s) = b_gamma (1 - C_gamma(s)) /
(s - A_m,gamma), C_gamma = k omega D F / (1 + k omega D F) and F(s) = theta / theta_c of the pitch reference model
(22).  Oracle: F from the characteristic polynomial of the pitch A_m with unit DC gain, the loop closed with
python-control, and the L1 norm as the integral of |g(t)| of the sampled impulse response."""
import numpy as np
import pytest
from scipy.linalg import expm

control = pytest.importorskip("control")

from hsv_casadi.control.controller import ControllerSettings  # noqa: E402
from hsv_casadi.control.scheduled import build_scheduled_controller  # noqa: E402
from hsv_casadi.control.scheduled_check import _gamma_condition  # noqa: E402


def _oracle(k, omega, fp, pitch):
    den_F = np.poly(np.array(pitch.A_m))  # det(sI - A_m)
    F = control.tf([den_F[-1]], den_F)  # theta / theta_c, unit DC gain
    L = k * omega * control.tf(np.array(fp.D_num, float), np.array(fp.D_den, float)) * F
    C = control.minreal(L / (1 + L), verbose=False)
    G = control.minreal(fp.b[0] * (1 - C) * control.tf([1.0], [1.0, -fp.A_m[0][0]]), verbose=False)
    # g(t) = c e^(At) b: 0.1-ms samples over the first 5 s (poles up to 42 rad/s), then 1 ms from the state at 5 s
    # to 300 s (the slowest poles, -0.10 1/s for the paper's design at k omega = 21.6, are e^-30 down there)
    sys = control.ss(G)
    A, B, C_out = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    total = 0.0
    for t, x0 in ((np.linspace(0.0, 5.0, 50_001), B[:, 0]), (np.linspace(0.0, 295.0, 295_001), expm(5.0 * A) @ B[:, 0])):
        x = control.initial_response(control.ss(A, B, C_out, 0), t, x0).states
        g = np.abs(C_out @ x)[0]
        total += float(np.sum((g[1:] + g[:-1]) / 2) * (t[1] - t[0]))
    return total


@pytest.mark.parametrize("which, gain, omega", [("paper", 1.0, 1.0), ("l1-scheduled", 3.0, 0.6)])
def test_the_flight_path_condition_is_the_l1_norm_of_g_gamma(which, gain, omega):
    settings = ControllerSettings() if which == "paper" else build_scheduled_controller().settings
    fp, pitch = settings.flight_path, settings.pitch
    assert pitch.A_m[1][0] != pitch.A_m[1][1]  # F's two coefficients are told apart
    k = gain * fp.feedback_gain
    # the trapezoid against l1_norm's own integration: measured 2.3e-9 (paper) and 1.1e-9 (l1-scheduled) relative
    assert _gamma_condition(k, omega, fp, pitch) == pytest.approx(_oracle(k, omega, fp, pitch), rel=1e-8)
