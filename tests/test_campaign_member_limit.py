"""The size limit of a campaign file's envelope members, at its edge: what the records can hold is 8-byte floats
over one 1-s window per second of the longest run accepted, per record, plus a 4096-byte npy header.  A member one
byte larger is refused from its declared size, before it is decompressed."""
import zipfile

import pytest

from hsv_casadi.core.validation import DURATION_RANGE
from sims import campaign as mc

from .test_campaign_integrity import TINY_SPEC
from .test_untrusted_campaign import _members, tiny  # noqa: F401 - the fixture: the same two-run campaign


@pytest.mark.parametrize("extra, refused", [(1, True), (0, False)])
def test_an_envelope_member_one_byte_over_what_its_records_can_hold_is_refused_unread(tiny, tmp_path, extra, refused):
    n_records = len(TINY_SPEC.run_ids())
    limit = 4096 + 8 * (1 + int(DURATION_RANGE[1] / 1.0)) * n_records
    members = _members(tiny.path)
    members["abs_V_error_mps.npy"] = bytes(limit + extra)  # zeros: a few kB compressed, not a valid npy
    path = tmp_path / "campaign.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    with pytest.raises(mc.CampaignError) as err:
        mc.load_campaign(path)
    assert (f"member abs_V_error_mps declares {limit + extra} bytes" in str(err.value)) == refused, str(err.value)
