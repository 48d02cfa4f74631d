"""``hsv margins --plot``: the Bode figure draws |L| and arg L of each loop, the phase margin as a bar up from
its -180 deg line, the gain margin as a bar from 0 dB, and every -180 deg + k 360 deg line in the phase panel's
view dashed (the critical phases the margins are read from)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import cont2discrete

import hsv_casadi.control.margin_figures as mf
from hsv_casadi.control.loop_margins import frequency_response, loop_margins

DT = 0.01


def _loop(name, gain, poles):
    """k / prod(s - p) sampled at DT (zero-order hold): a sampled loop with both crossovers."""
    den = np.poly(poles)
    n = len(poles)
    A = np.vstack([-den[1:], np.eye(n - 1, n)])
    B = np.eye(n, 1)
    C = np.zeros((1, n))
    C[0, -1] = gain
    Ad, Bd, Cd, _, _ = cont2discrete((A, B, C, np.zeros((1, 1))), DT)
    return SimpleNamespace(A=Ad, B=Bd, C=Cd, dt=DT, margins=loop_margins(Ad, Bd, Cd, 0.0, DT),
                           loop=SimpleNamespace(name=name, break_at="u"))


@pytest.fixture(scope="module")
def bode():
    loops = [_loop("slow", 4.0, [0.0, -1.0, -2.0]), _loop("fast", 30.0, [-0.5, -3.0, -5.0])]
    for lp in loops:
        assert math.isfinite(lp.margins.gain_crossover) and math.isfinite(lp.margins.phase_crossover)
    captured = {}
    with pytest.MonkeyPatch.context() as m:
        m.setattr(mf, "save_figure", lambda fig, path: captured.setdefault(path.name, fig) and path)
        mf.plot_margins(loops, "unused", "test")
    return loops, captured["bode.png"], captured["nichols.png"]


def test_each_loop_is_drawn_as_its_frequency_response(bode):
    loops, fig, _ = bode
    mag_ax, ph_ax = fig.axes
    for lp in loops:
        (line,) = [ln for ln in mag_ax.get_lines() if ln.get_label() == f"{lp.loop.name} ({lp.loop.break_at})"]
        w = np.asarray(line.get_xdata(), float)
        L = frequency_response(lp.A, lp.B, lp.C, 0.0, w, lp.dt)
        np.testing.assert_allclose(line.get_ydata(), 20 * np.log10(np.abs(L)), rtol=1e-12)
        assert w[0] == pytest.approx(1e-3) and math.pi / lp.dt * 0.99 < w[-1] < math.pi / lp.dt  # to Nyquist
    assert mag_ax.get_ylabel() == r"$|L|$ [dB]" and ph_ax.get_ylabel() == r"$\arg L$ [deg]"


def test_the_critical_phase_lines_in_view_are_dashed_and_each_phase_margin_bar_starts_on_one(bode):
    loops, fig, _ = bode
    _, ph_ax = fig.axes
    lo, hi = ph_ax.get_ylim()
    dashed = sorted(float(ln.get_ydata()[0]) for ln in ph_ax.get_lines() if ln.get_linestyle() == "--")
    expected = [v for v in range(-180 - 360 * 20, 360 * 20, 360) if lo <= v <= hi]
    assert expected and dashed == expected
    bars = [ln for ln in ph_ax.get_lines() if ln.get_linewidth() == 2.5]
    assert len(bars) == sum(math.isfinite(lp.margins.gain_crossover) for lp in loops) >= 1
    for bar, lp in zip(bars, [lp for lp in loops if math.isfinite(lp.margins.gain_crossover)]):
        crit, p = bar.get_ydata()
        assert (crit + 180.0) % 360.0 == pytest.approx(0.0, abs=1e-9) and lo <= crit <= hi
        assert p - crit == pytest.approx(math.degrees(lp.margins.phase_margin), rel=1e-12)


def test_the_margin_labels_name_their_values_in_the_legends_size(bode):
    loops, fig, _ = bode
    mag_ax, ph_ax = fig.axes
    labels = {t.get_text(): t for ax in (mag_ax, ph_ax) for t in ax.texts}
    for lp in loops:
        m = lp.margins
        for text in (f"GM {m.gain_margin_db:+.1f} dB", f"PM {math.degrees(m.phase_margin):.1f}°"):
            assert labels[text].get_fontsize() == 8.0, text
    assert {t.get_fontsize() for t in mag_ax.get_legend().get_texts()} == {8.0}


def test_the_grids_are_as_light_as_in_every_figure(bode):
    _, fig, nichols = bode
    for ax in fig.axes + nichols.axes:
        lines = [g for g in ax.get_xgridlines() + ax.get_ygridlines() if g.get_visible()]
        assert lines and {g.get_alpha() for g in lines} == {0.3}


def test_the_grid_masks_each_cell_by_its_reason_with_a_borderless_hatched_patch(monkeypatch):
    """plot_margin_grid on a 2 x 2 grid with one cell of each reason: one patch per masked cell, at the cell, in the
    reason's colour and hatch, drawn without an edge line (the hatch is the mark; a line would cover the neighbours)."""
    from types import SimpleNamespace

    from matplotlib.colors import to_rgba

    captured = []
    monkeypatch.setattr(mf, "save_figure", lambda fig, path: captured.append(fig) or path)
    values = {q: np.array([[1.0, np.nan], [np.nan, np.inf]]) for q, _, _ in mf.GRID_PANELS}
    grid = SimpleNamespace(V=np.array([4500.0, 4750.0]), h=np.array([30000.0, 32000.0]), loops=("elevator",),
                           trim_status=np.array([["trimmed", "no trim"], ["trimmed", "trimmed"]], dtype=object),
                           status={"elevator": np.array([["ok", ""], ["unstable", "ok"]], dtype=object)},
                           values={"elevator": values})
    mf.plot_margin_grid(grid, "unused.png")
    panels = [ax for ax in captured[0].axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == len(mf.GRID_PANELS)
    # 2.9 in per loop column and 2.5 in per margin row, plus the colour bars' and the legend's room
    np.testing.assert_allclose(captured[0].get_size_inches(), [2.9 * 1 + 1.2, 2.5 * len(mf.GRID_PANELS) + 1.0])
    expected = {(4750.0, 30.0): ("0.55", "//"), (4500.0, 32.0): ("tab:red", "xx"), (4750.0, 32.0): ("white", "++")}
    for ax in panels:
        found = {}
        for p in ax.patches:
            x, y = p.get_xy()
            found[(x + 125.0, round(y + 1.0, 9))] = (p.get_facecolor(), p.get_hatch(), p.get_linewidth())
        assert set(found) == set(expected)
        for cell, (color, hatch) in expected.items():
            assert found[cell] == (to_rgba(color), hatch, 0.0), cell


def test_the_grid_labels_v_under_the_bottom_row_and_h_beside_the_first_column_only(monkeypatch):
    """plot_margin_grid shares its axes (sharex, sharey), so each axis is named once: V [m/s] under every panel of the
    bottom margin row, h [km] beside every panel of the first loop column, no axis label elsewhere; the panels are
    lettered row by row."""
    captured = []
    monkeypatch.setattr(mf, "save_figure", lambda fig, path: captured.append(fig) or path)
    values = {q: np.array([[1.0, 2.0], [3.0, 4.0]]) for q, _, _ in mf.GRID_PANELS}
    ok = np.array([["ok", "ok"], ["ok", "ok"]], dtype=object)
    grid = SimpleNamespace(V=np.array([4500.0, 4750.0]), h=np.array([30000.0, 32000.0]), loops=("elevator", "nozzle"),
                           trim_status=np.full((2, 2), "trimmed", dtype=object), status={"elevator": ok, "nozzle": ok},
                           values={"elevator": values, "nozzle": values})
    mf.plot_margin_grid(grid, "unused.png")
    panels = [ax for ax in captured[0].axes if ax.get_label() != "<colorbar>"]
    rows, cols = len(mf.GRID_PANELS), 2
    assert len(panels) == rows * cols
    for k, ax in enumerate(panels):  # created row by row (plt.subplots)
        r, c = divmod(k, cols)
        assert ax.get_xlabel() == (r"$V$ [m/s]" if r == rows - 1 else ""), (r, c)
        assert ax.get_ylabel() == (r"$h$ [km]" if c == 0 else ""), (r, c)
        assert ax.get_title(loc="left").startswith(f"({'abcdefgh'[k]}) {grid.loops[c]}: {mf.GRID_PANELS[r][1]}")


def test_a_one_point_grid_draws_its_cell_one_envelope_step_wide_and_high(monkeypatch):
    """A single speed and altitude have no neighbour to size the cell: it is the envelope grid's step, 250 m/s by
    ENVELOPE_ALTITUDE_STEP (in km on the axis), centred on the point."""
    from hsv_casadi.control.envelope_grid import ENVELOPE_ALTITUDE_STEP, ENVELOPE_SPEED_STEP

    captured = []
    monkeypatch.setattr(mf, "save_figure", lambda fig, path: captured.append(fig) or path)
    values = {q: np.array([[np.nan]]) for q, _, _ in mf.GRID_PANELS}
    grid = SimpleNamespace(V=np.array([4750.0]), h=np.array([30000.0]), loops=("elevator",),
                           trim_status=np.array([["no trim"]], dtype=object),
                           status={"elevator": np.array([[""]], dtype=object)}, values={"elevator": values})
    mf.plot_margin_grid(grid, "unused.png")
    panels = [ax for ax in captured[0].axes if ax.get_label() != "<colorbar>"]
    for ax in panels:
        (patch,) = ax.patches
        assert (patch.get_x(), patch.get_width()) == pytest.approx((4750.0 - ENVELOPE_SPEED_STEP / 2, ENVELOPE_SPEED_STEP))
        assert (patch.get_y(), patch.get_height()) == pytest.approx(
            (30.0 - ENVELOPE_ALTITUDE_STEP / 2e3, ENVELOPE_ALTITUDE_STEP / 1e3))


def test_the_magnitude_panel_marks_0_db(bode):
    """The gain-margin bars rise from 0 dB: a thin black line across the magnitude panel marks it."""
    _, fig, _ = bode
    mag_ax, _ = fig.axes
    zero = [ln for ln in mag_ax.get_lines() if list(ln.get_ydata()) == [0, 0] and list(ln.get_xdata()) == [0, 1]]
    assert len(zero) == 1 and zero[0].get_color() == "k" and zero[0].get_linewidth() == 0.6
