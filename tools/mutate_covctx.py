"""pytest plugin for ``tools/mutate.py --coverage-map`` (standard library only).

Loaded with ``-p mutate_covctx`` (``tools/`` on ``PYTHONPATH``) while the suite runs under
coverage with per-test contexts.  It exports the running test's node id as ``HSV_MUTATE_CTX`` so
a Python subprocess the test starts (coverage's ``patch = subprocess``, parallel data files) can be
told apart: after each test, the subprocess data files that appeared (``HSV_MUTATE_COVDATA.*``) are
moved to ``HSV_MUTATE_COVDATA.sub/<n>.*`` and ``n`` -> node id is written to ``.sub/index.json``,
so that their lines count for that test, and it writes each test's call time to
``HSV_MUTATE_DURATIONS`` (JSON, node id -> seconds, setup + call + teardown) at the end.
"""
from __future__ import annotations

import glob
import json
import os

_durations: dict = {}


def pytest_runtest_setup(item):
    os.environ["HSV_MUTATE_CTX"] = item.nodeid


_index: dict = {}


def _collect_subprocess_data(nodeid):
    data = os.environ.get("HSV_MUTATE_COVDATA")
    if not data:
        return
    files = [f for f in glob.glob(glob.escape(data) + ".*") if not f.endswith(".sub")
             and f".pid{os.getpid()}." not in f]  # the test process's own data file stays
    if not files:
        return
    sub = data + ".sub"
    os.makedirs(sub, exist_ok=True)
    n = len(_index)
    _index[str(n)] = nodeid
    for k, f in enumerate(files):
        os.replace(f, os.path.join(sub, f"{n}.{k}"))
    with open(os.path.join(sub, "index.json"), "w") as fh:
        json.dump(_index, fh)


def pytest_runtest_logfinish(nodeid, location):
    _collect_subprocess_data(nodeid)


def pytest_runtest_logreport(report):
    _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    path = os.environ.get("HSV_MUTATE_DURATIONS")
    if path:
        with open(path, "w") as f:
            json.dump(_durations, f, indent=0, sort_keys=True)
