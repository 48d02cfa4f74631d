"""The run report's figures: one line per run named by its label in the legend, its data on the panel of its
quantity (in degrees where the label says so), the reference dashed beside the response."""
import math

import numpy as np

from sims import report as rp


def test_each_run_is_a_labelled_line_on_the_panel_of_its_quantity():
    t = np.linspace(0.0, 10.0, 201)
    runs = [{"t": t, "V_error": k + np.sin(t), "gamma_error": 1e-3 * (k + np.cos(t)), "V": 4590 + k * t,
             "V_r": 4590 + 0 * t, "gamma": 1e-3 * k * t, "gamma_r": 0 * t, "delta_e": 0.01 * k + 0 * t,
             "phi": 0.02 * k + 0 * t, "beta_c": 0.2 + 0 * t} for k in (0, 1)]
    labels = ["κ = 0", "κ = 1"]
    figs = dict(rp._run_figures(labels, runs))
    assert list(figs) == ["Tracking errors", "References and responses", "Effectors"]
    err_V, err_g = figs["Tracking errors"].axes
    assert [t_.get_text() for t_ in err_V.get_legend().get_texts()] == labels
    for run, line in zip(runs, err_g.get_lines()):
        np.testing.assert_allclose(line.get_ydata(), run["gamma_error"] * 180 / math.pi, rtol=1e-15)
    V_ax = figs["References and responses"].axes[0]
    named = [ln.get_label() for ln in V_ax.get_lines()]
    assert named[:2] == ["κ = 0", "V_r"] and named[2] == "κ = 1"
    assert V_ax.get_lines()[1].get_linestyle() == "--"
    # every line, the dashed references too, is drawn over time: the run's t on x, its quantity on y
    for fig in figs.values():
        for ax in fig.axes:
            for line in ax.get_lines():
                np.testing.assert_array_equal(line.get_xdata(), t)
    np.testing.assert_array_equal(V_ax.get_lines()[1].get_ydata(), runs[0]["V_r"])
    assert [ax.get_ylabel() for ax in figs["Effectors"].axes] == ["δ_e [deg]", "φ [deg]", "β_c [-]"]


def test_the_multipliers_legend_finds_its_own_place_whatever_the_users_matplotlibrc_says():
    """loc='best' is given, not taken from rcParams: a user's legend.loc does not move it over the curves."""
    t = np.linspace(0.0, 10.0, 51)
    run = {"t": t, **{k: 0.1 * np.sin(t) for k in ("V_error", "gamma_error", "V", "gamma", "delta_e", "phi", "beta_c")},
           "p0": 1 + 0.1 * np.sin(t), "p1": 1 - 0.05 * t / 10}
    plt = rp._plt()
    with plt.rc_context({"legend.loc": "lower right"}):
        figs = dict(rp._run_figures(["run"], [run], ("eps_CL_alpha", "eps_CD_alpha")))
    ax = figs["Uncertainty multipliers (1 = nominal)"].axes[0]
    assert [t_.get_text() for t_ in ax.get_legend().get_texts()] == ["eps_CL_alpha", "eps_CD_alpha"]
    assert ax.get_legend()._loc == 0  # matplotlib's code of "best"


def test_every_run_figure_is_8_in_wide_and_as_tall_as_its_panels():
    """The report's figures share the page width, 8 in, and are 1.9 in per panel plus 0.6 in for the title; the
    multipliers' single panel is 2.8 in tall (one 1.9-in panel, the title and a legend row)."""
    t = np.linspace(0.0, 10.0, 51)
    run = {"t": t, **{k: 0.1 * np.sin(t) for k in ("V_error", "gamma_error", "V", "gamma", "delta_e", "phi", "beta_c")},
           "p0": 1 + 0.1 * np.sin(t)}
    figs = dict(rp._run_figures(["run"], [run], ("eps_CL_alpha",)))
    sizes = {title: tuple(fig.get_size_inches()) for title, fig in figs.items()}
    assert sizes == {"Tracking errors": (8.0, 1.9 * 2 + 0.6), "References and responses": (8.0, 1.9 * 2 + 0.6),
                     "Effectors": (8.0, 1.9 * 3 + 0.6), "Uncertainty multipliers (1 = nominal)": (8.0, 2.8)}
    rp._plt().close("all")
