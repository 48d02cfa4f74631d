"""``python -m hsv_casadi``: the same CLI as the ``hsv`` script."""
import sys

from hsv_casadi.cli.main import main

sys.exit(main())
