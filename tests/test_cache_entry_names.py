"""An entry folder of the cache is one path component of the cache folder, never a way out of it."""
import os

import pytest

from hsv_casadi.core import cache_folder


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", "../outside", "/etc", f"x{os.sep}"])
def test_a_name_that_is_not_one_path_component_is_refused_before_anything_is_created(tmp_path, name):
    root = tmp_path / "cache"
    root.mkdir(mode=0o700)
    with pytest.raises(ValueError, match="not a cache entry folder name"):
        cache_folder.entry_folder(root, name, create=True)
    assert list(root.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["cache"]


def test_a_missing_entry_is_none_and_create_makes_it_private(tmp_path):
    root = tmp_path / "cache"
    root.mkdir(mode=0o700)
    assert cache_folder.entry_folder(root, "k-0123") is None
    folder = cache_folder.entry_folder(root, "k-0123", create=True)
    assert folder == root / "k-0123" and folder.is_dir() and (folder.stat().st_mode & 0o777) == 0o700
    assert cache_folder.entry_folder(root, "k-0123") == folder  # found again, not created twice
