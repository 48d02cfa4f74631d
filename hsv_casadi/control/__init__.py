"""Controllers: the paper's three L1 loops, the fixed-gain baseline, and the command filters.

* :mod:`.design` - the loop design numbers (one place); :mod:`.l1_check` - the L1-norm condition (18);
* :mod:`.l1` - the projection-based adaptation law (15), (24), (31);
* :mod:`.loop` - one L1 loop discretized at the controller period;
* :mod:`.references` - the reference filters (38)-(41); :mod:`.kappa_filter` - eqs. (36)-(37);
* :mod:`.controller` - the sampled-data L1 controller with allocation; :mod:`.baseline` - fixed-gain PI;
* :mod:`.pitch_margins` - the baseline pitch loop's classical margins (python-control, optional).
"""
from .baseline import BaselineSettings, build_baseline
from .controller import AUX_NAMES, Controller, ControllerSettings, build_controller, init_function
from .design import EstimateBounds, LoopDesign, flight_path_loop, pitch_loop, velocity_loop
from .pitch_margins import PitchLoopMargins, margins_summary, pitch_loop_margins, pitch_loop_transfer

__all__ = ["AUX_NAMES", "BaselineSettings", "Controller", "ControllerSettings", "EstimateBounds", "LoopDesign",
           "PitchLoopMargins", "build_baseline", "build_controller", "flight_path_loop", "init_function",
           "margins_summary", "pitch_loop", "pitch_loop_margins", "pitch_loop_transfer", "velocity_loop"]
