"""``python -m hsv_casadi.cli``: the same CLI as the ``hsv`` script."""
from .main import entry

entry()
