"""``python -m hsv_casadi.cli``: the same CLI as the ``hsv`` script."""
import os
import sys

# ``python -m`` puts the working folder first on the import path: a user's trim.py or sims.py there
# would shadow this package's modules.  Drop it before anything else is imported (the package itself
# is found through its installation).
if sys.path and os.path.abspath(sys.path[0] or os.curdir) == os.getcwd() and not getattr(sys.flags, "safe_path", False):
    del sys.path[0]

from .main import entry  # noqa: E402

entry()
