"""The benchmark harness behind ``hsv bench`` (top layer, beside the command line; nothing below imports it).

``benchmark`` runs and reports the benchmark; ``timing`` is what it times (one definition each);
``acceptance`` the speed-up ratios measured interleaved; ``python_reference`` and ``numpy_reference``
the plain-Python closed loops it measures against.  Importing the package imports none of them.
"""
