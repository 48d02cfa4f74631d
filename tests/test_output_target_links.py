"""check_output_target names a broken link exactly: dangling (and where it points) or a loop, at the target or on
its way, and says nothing was written."""
import os

import pytest

from hsv_casadi.core.output_folder import OutputTargetError, check_output_target


def _message(target) -> str:
    with pytest.raises(OutputTargetError) as err:
        check_output_target(target, "--out")
    return str(err.value)


def test_a_dangling_link_is_named_with_where_it_points(tmp_path):
    os.symlink(tmp_path / "elsewhere" / "new", tmp_path / "out")
    assert _message(tmp_path / "out") == (f"--out {tmp_path / 'out'}: is a dangling link (to "
                                          f"{tmp_path / 'elsewhere' / 'new'}); nothing was written")
    assert _message(tmp_path / "out" / "run") == (f"--out {tmp_path / 'out' / 'run'}: is a dangling link (to "
                                                  f"{tmp_path / 'elsewhere' / 'new'}) ({tmp_path / 'out'} on its way);"
                                                  " nothing was written")


def test_a_link_loop_is_named_as_one(tmp_path):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    assert _message(tmp_path / "a") == f"--out {tmp_path / 'a'}: is a link loop; nothing was written"
    assert _message(tmp_path / "a" / "x") == (f"--out {tmp_path / 'a' / 'x'}: is a link loop ({tmp_path / 'a'} on its "
                                              "way); nothing was written")
    assert not (tmp_path / "elsewhere").exists()
