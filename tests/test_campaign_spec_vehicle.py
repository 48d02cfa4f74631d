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


def test_a_study_campaigns_runs_are_uncertain_even_when_the_study_flies_the_nominal_vehicle():
    """A study file may say nominal = true (its own `hsv simulate`); in a campaign every run is a realization or a
    corner of the uncertainty: seed runs carry their seed, corner runs their corner, none is nominal."""
    import dataclasses

    from sims import campaign as mc
    from sims.study import Study

    base = Study.default()
    study = dataclasses.replace(base, options=dataclasses.replace(base.options, nominal=True))
    spec = mc.CampaignSpec(study=study, runs=2, seed=5, corners=True)
    seed_run, corner_run = spec.options("seed", 6), spec.options("corner", 17)
    assert (seed_run.nominal, seed_run.seed, seed_run.uncertainty_corner) == (False, 6, None)
    assert (corner_run.nominal, corner_run.uncertainty_corner) == (False, 17)
