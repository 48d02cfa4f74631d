"""``python -m hsv_casadi``: the same CLI as the ``hsv`` script."""
from hsv_casadi.cli.main import entry

entry()
