"""``campaign.npz`` members carry fixed metadata, so that equal campaigns give equal bytes (issue 21, drawn mutant).

``sims.campaign.storage._write_npz`` is ``np.savez_compressed`` without the wall-clock timestamps:
every member is dated 1980-01-01 00:00:00 with permissions rw-r--r-- (0o644), deflated, and the arrays
read back unchanged; two writes of the same arrays are byte-identical.
"""
import zipfile

import numpy as np

from sims.campaign.storage import _write_npz


def test_npz_members_have_fixed_date_and_permissions_and_round_trip(tmp_path):
    arrays = {"a": np.arange(12.0).reshape(3, 4), "ids": np.array([3, 1, 2], dtype=np.int64)}
    p1, p2 = tmp_path / "one.npz", tmp_path / "two.npz"
    _write_npz(p1, arrays)
    _write_npz(p2, arrays)
    assert p1.read_bytes() == p2.read_bytes()
    with zipfile.ZipFile(p1) as zf:
        infos = zf.infolist()
        assert [i.filename for i in infos] == ["a.npy", "ids.npy"]
        for i in infos:
            assert i.date_time == (1980, 1, 1, 0, 0, 0)
            assert i.external_attr >> 16 == 0o644
            assert i.compress_type == zipfile.ZIP_DEFLATED
    with np.load(p1) as z:
        for k, v in arrays.items():
            assert z[k].dtype == v.dtype and np.array_equal(z[k], v)
