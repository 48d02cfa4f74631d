"""Controllers: the paper's three L1 loops, the fixed-gain baseline, and the command filters.

* :mod:`.design` - the loop design numbers (one place); :mod:`.l1_check` - the L1-norm condition (18);
* :mod:`.l1` - the projection-based adaptation law (15), (24), (31);
* :mod:`.loop` - one L1 loop discretized at the controller period;
* :mod:`.references` - the reference filters (38)-(41); :mod:`.kappa_filter` - eqs. (36)-(37);
* :mod:`.controller` - the sampled-data L1 controller with allocation; :mod:`.baseline` - fixed-gain PI;
* :mod:`.scheduled` - ``l1-scheduled``;
* :mod:`.pitch_margins` - the baseline pitch loop's classical margins (python-control, optional).

The names below are imported from their modules on first use (:mod:`hsv_casadi.core.lazy`).
"""
from hsv_casadi.core.lazy import lazy_exports

_EXPORTS = {
    **dict.fromkeys(("BaselineSettings", "build_baseline"), "baseline"),
    **dict.fromkeys(("AUX_NAMES", "Controller", "ControllerSettings", "build_controller", "init_function"), "controller"),
    **dict.fromkeys(("EstimateBounds", "LoopDesign", "flight_path_loop", "pitch_loop", "velocity_loop"), "design"),
    **dict.fromkeys(("PitchLoopMargins", "margins_summary", "pitch_loop_margins", "pitch_loop_transfer"),
                    "pitch_margins"),
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
