"""A campaign's vehicle overrides: (name, value) pairs, normalized, and anything else refused by name."""
import pytest

from sims import campaign as mc


def test_vehicle_overrides_become_sorted_float_pairs_whatever_their_form():
    as_dict = mc.CampaignSpec(runs=1, vehicle={"pitch_inertia": 2, "mass": "1.5"})
    as_pairs = mc.CampaignSpec(runs=1, vehicle=[("pitch_inertia", 2.0), ("mass", 1.5)])
    assert as_dict.vehicle == as_pairs.vehicle == (("mass", 1.5), ("pitch_inertia", 2.0))


@pytest.mark.parametrize("vehicle", [5, [("mass",)], [("mass", "heavy")], [("mass", 1.0, 2.0)]])
def test_vehicle_overrides_that_are_not_name_value_pairs_are_refused_naming_them(vehicle):
    with pytest.raises(mc.CampaignError, match=r"vehicle must be \(name, value\) pairs, got "):
        mc.CampaignSpec(runs=1, vehicle=vehicle)
