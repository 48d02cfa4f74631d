"""Replacing an earlier output without renameat2: if the new folder cannot be moved into place, the earlier
output is moved back whole, and the failure propagates."""
import errno
import os

import pytest

import hsv_casadi.core.output_folder as of
from hsv_casadi.export.c_library import prepare_export


def test_a_failed_move_into_place_puts_the_earlier_output_back(tmp_path, monkeypatch):
    target = tmp_path / "out"
    stage = prepare_export(target)
    (stage.path / "a.txt").write_text("first")
    stage.commit({"tool": "test"})
    stage = prepare_export(target)
    (stage.path / "a.txt").write_text("second")
    real_rename = os.rename

    def rename(src, dst):
        if os.fspath(src) == os.fspath(stage.path) and os.fspath(dst) == os.fspath(target):
            raise OSError(errno.EXDEV, "cross-device link")
        real_rename(src, dst)

    monkeypatch.setattr(of, "_exchange", lambda a, b: False)  # as on a system without RENAME_EXCHANGE
    monkeypatch.setattr(of.os, "rename", rename)
    with pytest.raises(OSError, match="cross-device"):
        stage.commit({"tool": "test"})
    monkeypatch.undo()
    assert (target / "a.txt").read_text() == "first"  # the earlier output, back in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing left aside, no stage left behind
