"""A CampaignSpec is a value: frozen (a run cannot change the spec its results are filed under) and hashable, two
equal specs one key."""
import dataclasses

import pytest

from sims.campaign.spec import CampaignSpec


def test_a_campaign_spec_cannot_be_changed_in_place_and_equal_specs_hash_alike():
    spec = CampaignSpec(runs=3, seed=7)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.runs = 4
    assert hash(spec) == hash(CampaignSpec(runs=3, seed=7)) and len({spec, CampaignSpec(runs=3, seed=7)}) == 1
    assert dataclasses.replace(spec, runs=4).runs == 4 and spec.runs == 3  # a changed spec is a new one
