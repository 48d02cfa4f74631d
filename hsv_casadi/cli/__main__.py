"""``python -m hsv_casadi.cli``: the same CLI as the ``hsv`` script."""
import sys

from .main import main

sys.exit(main())
