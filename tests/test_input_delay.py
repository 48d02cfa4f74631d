"""``--input-delay`` (issue 22): a pure delay of whole periods inside the generated step, and the nonlinear
closed loop against the linear time-delay margin of hsv margins."""
import numpy as np
import pytest

from hsv_casadi.cli.main import main
from hsv_casadi.control.input_delay import delay_periods, delayed
from hsv_casadi.control.loop_analysis import build, sampled_loop
from hsv_casadi.control.loop_margins import delayed_loop_stable
from hsv_casadi.core.errors import InputRangeError


def test_zero_delay_is_the_controller_itself(nominal_trim):
    ctrl = build("l1", nominal_trim)
    assert delayed(ctrl, 0) is ctrl and delay_periods(0.0, 1e-3) == 0
    assert delayed(ctrl, 3) is delayed(ctrl, 3) and delayed(ctrl, 3).n_state == ctrl.n_state + 9


@pytest.mark.parametrize("periods", [-1, 2.0, 1.5, "3"])
def test_a_delay_that_is_not_a_whole_number_of_periods_is_a_programming_error(nominal_trim, periods):
    """delay_periods converts seconds for the CLI; delayed itself takes an int >= 0 and says so otherwise."""
    ctrl = build("l1", nominal_trim)
    with pytest.raises(ValueError, match=r"^periods must be a whole number >= 0, got "):
        delayed(ctrl, periods)


@pytest.mark.parametrize("N", [1, 3])  # one period: the line holds one command and passes nothing on
def test_the_plant_gets_the_command_of_n_periods_ago(nominal_trim, N):
    pt = nominal_trim
    ctrl = build("baseline", pt)
    late = delayed(ctrl, N)
    c = ctrl.initial_state(pt.x, pt.u, 0.0, pt.V, pt.gamma)
    cd = late.initial_state(pt.x, pt.u, 0.0, pt.V, pt.gamma)
    np.testing.assert_array_equal(cd[ctrl.n_state:], np.tile(pt.u, N))  # the line starts on the trim input
    rng = np.random.default_rng(0)
    sent, got = [], []
    for k in range(8):
        x = np.asarray(pt.x) + 1e-3 * rng.standard_normal(7) * np.r_[1, 1, 0.01, 0.01, 0.01, 0.01, 0.01]
        c_next, u, aux = (np.asarray(v).ravel() for v in ctrl.step(c, x, pt.V + 5, 0.0, 0.0))
        cd_next, ud, auxd = (np.asarray(v).ravel() for v in late.step(cd, x, pt.V + 5, 0.0, 0.0))
        np.testing.assert_array_equal(auxd, aux)  # the controller itself runs unchanged
        np.testing.assert_array_equal(cd_next[:ctrl.n_state], c_next)
        sent.append(u)
        got.append(ud)
        c, cd = c_next, cd_next
    for k in range(8):
        np.testing.assert_array_equal(got[k], sent[k - N] if k >= N else pt.u)


def test_a_delay_that_is_not_whole_periods_is_one_line_exit_2(capsys):
    with pytest.raises(InputRangeError, match=r"0.0015 s is not a whole number of controller periods"):
        delay_periods(0.0015, 1e-3)
    assert main(["simulate", "--input-delay", "0.0015", "--duration", "0.01", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a whole number of controller periods (dt = 0.001 s)" in err and len(err.splitlines()) == 1
    assert main(["simulate", "--input-delay", "-1", "--duration", "0.01", "--no-plots"]) == 2


@pytest.mark.parametrize("name,duration", [("l1", 30.0), ("baseline", 25.0)])
def test_delay_below_the_margin_stays_bounded_and_above_it_diverges(nominal_trim, name, duration):
    """0.8 x and 1.25 x the elevator loop's time-delay margin, on every actuator, from a 1e-4 rad alpha offset."""
    from sims.closed_loop import run_closed_loop

    pt = nominal_trim
    loop = sampled_loop(name, pt, "elevator")
    tdm, dt = loop.margins.delay_margin, loop.dt
    w = np.r_[pt.V, pt.gamma, pt.kappa, pt.p]
    growth = {}
    for factor in (0.8, 1.25):
        N = int(round(factor * tdm / dt))
        # the linear prediction for this one loop
        assert delayed_loop_stable(loop.A, loop.B, loop.C, 0.0, N) == (factor < 1)
        ctrl = delayed(build(name, pt), N)
        X0 = np.r_[pt.x, ctrl.initial_state(pt.x, pt.u, pt.kappa, pt.V, pt.gamma)]
        X0[2] += 1e-4
        r = run_closed_loop(ctrl, X0, lambda a, b: np.tile(w[:, None], (1, b - a)), int(round(duration / dt)),
                            log_every=10, backend="vm", on_divergence="stop")
        t, q = np.asarray(r.t), np.abs(np.asarray(r.history["q"]))
        growth[factor] = (q[t > t.max() - 5].max() / q[(t > 1) & (t < 6)].max(), r.diverged)
    assert growth[0.8][1] is None and growth[0.8][0] < 0.1, growth  # decays
    assert growth[1.25][1] is not None or growth[1.25][0] > 100, growth  # grows a hundredfold or leaves the envelope
