"""One sampled-data L1 loop step against the laws written out from eqs. (14)-(16), (23)-(25), (30)-(32).

The expected step is rebuilt here from the loop's matrices with SciPy (exact ZOH of the predictor),
so a slip in the adaptation input of an estimate, the truncated norm or the predictor input eta
shows up; in closed loop the chi channel moves the tracking errors by less than the golden
tolerances, so only this test sees it.
"""
import numpy as np
import pytest
from scipy.linalg import expm

from hsv_casadi.control import l1
from hsv_casadi.control.design import flight_path_loop, pitch_loop, velocity_loop
from hsv_casadi.control.loop import loop_step

DT = 1e-3


def _zoh(A, b, dt):
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, b
    E = expm(M * dt)
    return E[:n, :n], E[:n, n]


@pytest.mark.parametrize("norm", ["truncated", "instantaneous"])
@pytest.mark.parametrize("make", [pitch_loop, flight_path_loop, velocity_loop])
def test_loop_step_follows_the_written_out_laws(make, norm):
    loop = make()
    st = loop_step(loop, DT, norm)
    L = st.layout
    rng = np.random.default_rng(3)
    Am, b, _ = (np.asarray(m, dtype=float) for m in loop.matrices())
    b = b.reshape(-1)
    Ad, Bd = _zoh(Am, b, DT)
    Pb = np.asarray(st.P) @ b
    B, G, eps = loop.bounds, loop.adaptation_gain, loop.bounds.epsilon
    for _ in range(5):
        s = np.zeros(st.step.size1_in(0))
        s[L["x_hat"]] = rng.normal(size=loop.n) * 0.01
        for name in ("omega", "chi", "sigma"):
            lo, hi = getattr(B, name)
            s[L[name]] = lo + (hi - lo) * rng.uniform(0.3, 0.7)  # inside: projection inactive or smooth
        s[L["z"]] = rng.normal(size=s[L["z"]].size) * 0.01
        s[L["norm"]] = rng.uniform(0.0, 0.02)
        x = rng.normal(size=loop.n) * 0.01
        r, u = rng.normal() * 0.01, rng.normal()
        s_next, eta = (np.asarray(v).ravel() for v in st.step(s, x, r, u))

        nrm = max(s[L["norm"]][0], np.max(np.abs(x))) if norm == "truncated" else np.max(np.abs(x))
        y = -(s[L["x_hat"]] - x) @ Pb
        omega = l1.projected_update(s[L["omega"]][0], y * u, G, DT, B.omega, eps)
        chi = l1.projected_update(s[L["chi"]][0], y * nrm, G, DT, B.chi, eps)
        sigma = l1.projected_update(s[L["sigma"]][0], y, G, DT, B.sigma, eps)
        eta_want = omega * u + chi * nrm + sigma
        assert s_next[L["norm"]][0] == pytest.approx(nrm, rel=1e-14)
        for name, want in (("omega", omega), ("chi", chi), ("sigma", sigma)):
            assert s_next[L[name]][0] == pytest.approx(want, rel=1e-12, abs=1e-15), name
        assert eta[0] == pytest.approx(eta_want, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(s_next[L["x_hat"]], Ad @ s[L["x_hat"]] + Bd * eta_want, rtol=1e-9, atol=1e-15)
