"""A campaign worker ends itself when the process that started it is gone (``_exit_with_parent``).

Exercised in-process with ``os.getppid``, ``os._exit``, ``time.sleep`` and the watcher thread replaced,
so that each path is decided, not raced: a worker whose parent already died exits at once (before
any watcher is started), a live parent gets a daemon watcher that exits with status 1 the first
time the parent id changes, and not before.
"""
import pytest

from sims.campaign import executors


class _Exited(Exception):
    pass


@pytest.fixture
def patched(monkeypatch):
    calls = {"exit": [], "threads": [], "sleeps": 0, "ppid": [], "prctl": []}

    class FakeLibc:  # the test process must not get a parent-death signal of its own
        def prctl(self, *args):
            calls["prctl"].append(args)
            return 0

    def fake_exit(code):
        calls["exit"].append(code)
        raise _Exited(code)

    class FakeThread:
        def __init__(self, target, name, daemon):
            calls["threads"].append(self)
            self.target, self.name, self.daemon, self.started = target, name, daemon, False

        def start(self):
            self.started = True

    def fake_sleep(seconds):
        assert seconds == executors.ORPHAN_EXIT_S
        calls["sleeps"] += 1

    monkeypatch.setattr(executors.ctypes, "CDLL", lambda name, use_errno: FakeLibc())
    monkeypatch.setattr(executors.sys, "platform", "linux")
    monkeypatch.setattr(executors.os, "_exit", fake_exit)
    monkeypatch.setattr(executors.os, "getppid", lambda: calls["ppid"].pop(0))
    monkeypatch.setattr(executors.threading, "Thread", FakeThread)
    monkeypatch.setattr(executors.time, "sleep", fake_sleep)
    return calls


def test_a_worker_whose_parent_is_already_gone_exits_before_starting_a_watcher(patched):
    patched["ppid"] = [1, 1, 1]  # re-parented to init: not the pid it was given
    with pytest.raises(_Exited):
        executors._exit_with_parent(4242)
    assert patched["exit"] == [1] and patched["threads"] == []
    assert patched["prctl"] == [(1, executors.signal.SIGTERM, 0, 0, 0)]  # PR_SET_PDEATHSIG, asked first


def test_a_live_parent_gets_a_daemon_watcher_that_exits_when_the_parent_id_changes(patched):
    patched["ppid"] = [4242]  # the check at start: the parent is alive
    executors._exit_with_parent(4242)
    assert patched["exit"] == [] and len(patched["threads"]) == 1
    watcher = patched["threads"][0]
    assert watcher.started and watcher.daemon and watcher.name == "hsv-orphan-watch"
    patched["ppid"] = [4242, 4242, 4242, 1]  # alive for three checks, then gone
    with pytest.raises(_Exited):
        watcher.target()
    assert patched["exit"] == [1] and patched["sleeps"] == 3 and patched["ppid"] == []
