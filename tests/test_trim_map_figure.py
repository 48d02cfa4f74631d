"""``hsv trim-map --plot``: the figure is a 2 x 2 grid of alpha, beta, delta_e, phi over V-h, each varying
field with its own colour bar in the field's unit, the untrimmable points marked by reason."""
import importlib
import math

import numpy as np
import pytest

tm = importlib.import_module("trim.trim_map")  # the module (``trim.trim_map`` is also the function's name)


@pytest.fixture(scope="module")
def figure():
    """A synthetic 6 x 5 map (fields linear in V and h, phi constant as at kappa = 0, one corner untrimmable)."""
    V = np.linspace(4000.0, 5000.0, 6)
    h = np.linspace(30e3, 40e3, 5)
    Vg, Hg = np.meshgrid(V, h)
    s = (Vg - 4000.0) / 1000.0 + (Hg - 30e3) / 10e3
    values = {k: np.full(Vg.shape, np.nan) for k in tm.MAP_QUANTITIES}
    values.update(alpha=np.radians(1.0 + s), beta=0.1 + 0.2 * s, delta_e=np.radians(-2.0 + s),
                  phi=np.zeros(Vg.shape))
    status = np.zeros(Vg.shape, dtype=int)
    status[-1, -1] = tm.STATUS_NAMES.index("throttle")
    for k in ("alpha", "beta", "delta_e", "phi"):
        values[k][-1, -1] = np.nan
    captured = []
    with pytest.MonkeyPatch.context() as m:
        m.setattr(tm, "save_figure", lambda fig, path, dpi: captured.append(fig) or path)
        tm.plot_trim_map(tm.TrimMap(V, h, 0.0, 0.0, status, values, {}), "unused")
    return captured[0]


def _panels(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def test_four_panels_in_two_rows_and_two_columns_titled_by_their_field(figure):
    panels = _panels(figure)
    assert [ax.get_title() for ax in panels] == ["angle of attack α [deg]", "throttle β [-]", "elevator δe [deg]",
                                                 "nozzle φ [deg]"]
    assert {ax.get_subplotspec().get_geometry()[:2] for ax in panels} == {(2, 2)}
    assert [ax.get_subplotspec().get_geometry()[2] for ax in panels] == [0, 1, 2, 3]
    # one V axis and one h axis for all four: zooming one panel moves the others, the same point in each
    for ax in panels[1:]:
        assert panels[0].get_shared_x_axes().joined(panels[0], ax)
        assert panels[0].get_shared_y_axes().joined(panels[0], ax)
    for ax in panels:
        assert ax.get_xlabel() == "speed V [m/s]" and ax.get_ylabel() == "altitude h [km]"
        assert ax.get_xlim() == pytest.approx((4000.0, 5000.0)) and ax.get_ylim() == pytest.approx((30.0, 40.0))


def test_each_varying_field_has_a_colour_bar_over_its_range_in_its_unit(figure):
    bars = [ax for ax in figure.axes if ax.get_label() == "<colorbar>"]
    assert [ax.get_ylabel() for ax in bars] == ["angle of attack α [deg]", "throttle β [-]", "elevator δe [deg]"]
    # in degrees (the field is stored in radians); the colour scale spans the trimmed values
    for ax, (lo, hi) in zip(bars, [(1.0, 2.8), (0.1, 0.46), (-2.0, -0.2)]):
        b0, b1 = sorted(ax.get_ylim())
        assert b0 <= lo + 1e-9 and b1 >= hi - 1e-9 and b1 - b0 < 1.5 * (hi - lo)
    # the constant nozzle field is shown as its value, not a colour scale
    (phi,) = [ax for ax in _panels(figure) if ax.get_title().startswith("nozzle")]
    assert "nozzle φ = 0" in [c.get_label() for c in phi.collections]
    marked = [c for c in phi.collections if c.get_label() == "no trim: throttle"]
    np.testing.assert_allclose(marked[0].get_offsets(), [[5000.0, 40.0]])
    # the figure's marker areas: an untrimmable point (22 pt^2) stands out of the constant field's dots (8 pt^2)
    dots = [c for c in phi.collections if c.get_label() == "nozzle φ = 0"]
    assert list(marked[0].get_sizes()) == [22.0] and list(dots[0].get_sizes()) == [8.0]
    assert math.isclose(figure.get_size_inches()[0], 12.0)
