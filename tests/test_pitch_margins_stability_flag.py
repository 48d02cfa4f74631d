"""``closed_loop_stable`` of the baseline pitch loop when the loop gain is below its gain margin (issue 21).

At the nominal trim the open loop is unstable and the gain margin is a gain-reduction margin of
0.318 (README): with every pitch gain scaled by 0.2 the closed loop must be unstable.  The test's own
oracle is the eigenvalues of A - B C of the loop (a complex pair at +0.14 1/s, measured), and the same
loop at factor 1 is stable.  (A drawn mutant that took real parts below 1 for stable survived: no test
had an unstable loop.)
"""
import dataclasses

import numpy as np
import pytest

import hsv_casadi.control.pitch_margins as pm


@pytest.mark.parametrize("factor, stable", [(0.2, False), (1.0, True)])
def test_stability_flag_follows_the_closed_loop_poles(nominal_trim, monkeypatch, factor, stable):
    designed = pm.baseline_gains

    def scaled(*args, **kwargs):
        g = designed(*args, **kwargs)
        return dataclasses.replace(g, k_theta=factor * g.k_theta, k_q=factor * g.k_q, k_i_theta=factor * g.k_i_theta)

    monkeypatch.setattr(pm, "baseline_gains", scaled)
    loop = pm.pitch_loop_transfer(nominal_trim)
    poles = np.linalg.eigvals(loop.A - loop.B @ loop.C)
    worst = max(p.real for p in poles if abs(p) >= 1e-9)
    assert (worst < 0) == stable
    assert pm.pitch_loop_margins(nominal_trim).closed_loop_stable is stable


@pytest.mark.parametrize("module, name", [("pitch_margins", "PitchLoopMargins"), ("loop_analysis", "LoopSpec"),
                                          ("loop_analysis", "SampledLoop"), ("loop_analysis", "RestLinearization"),
                                          ("loop_analysis", "ClosedLoop"), ("loop_margins", "LoopMargins")])
def test_loop_analysis_results_are_values_that_cannot_be_changed_after_the_fact(module, name):
    """A result is computed once and handed around (tables, JSON, figures): none can be edited in place."""
    import importlib

    cls = getattr(importlib.import_module(f"hsv_casadi.control.{module}"), name)
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen


def test_the_pitch_margins_of_a_trim_cannot_be_edited(nominal_trim):
    m = pm.pitch_loop_margins(nominal_trim)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.closed_loop_stable = not m.closed_loop_stable
