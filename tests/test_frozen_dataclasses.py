"""Values that cannot be changed after the fact: every dataclass of hsv_casadi/, allocation/, trim/ and sims/ is
frozen (settings, designs, results handed to tables, JSON, figures and compiled code, and keys of caches), except
one that changes on purpose, named here with why."""
import dataclasses
import importlib

import pytest

from tests.project_classes import project_dataclasses

#: Changed on purpose, with why.
MUTABLE = {
    "hsv_casadi.core.output_folder.StagedOutput": "a staging folder that records its own commit (commit() sets it)",
}

#: Every frozen dataclass, by module (a new one is added here; one that becomes mutable fails the test).
FROZEN = {
    "allocation.closed_form": ('AllocationGuards', 'AllocationResult'),
    "allocation.osqp_allocator": ('QPAllocationResult',),
    "allocation.qp": ('ExactAllocationResult', 'QPAllocatorSettings'),
    "hsv_casadi.bench.numpy_reference": ('LoopMatrices',),
    "hsv_casadi.control.baseline": ('BaselineGains', 'BaselineSettings'),
    "hsv_casadi.control.controller": ('Controller', 'ControllerSettings', 'FrontEnd'),
    "hsv_casadi.control.design": ('EstimateBounds', 'LoopDesign'),
    "hsv_casadi.control.kappa_filter": ('KappaFilterSettings',),
    "hsv_casadi.control.loop": ('LoopStep',),
    "hsv_casadi.control.loop_analysis": ('ClosedLoop', 'LoopSpec', 'RestLinearization', 'SampledLoop'),
    "hsv_casadi.control.loop_margins": ('LoopMargins',),
    "hsv_casadi.control.margin_grid": ('MarginGrid',),
    "hsv_casadi.control.pitch_margins": ('PitchLoopMargins',),
    "hsv_casadi.control.references": ('ReferenceFilterSettings', 'ReferenceScenario', 'ReferenceTrajectory'),
    "hsv_casadi.control.scheduled": ('FlightPathSchedule', 'GridTrims', 'ScheduleSettings'),
    "hsv_casadi.control.scheduled_check": ('CheckRow',),
    "hsv_casadi.control.velocity_schedule": ('VelocitySchedule',),
    "hsv_casadi.core.codegen": ('CodegenOptions', 'GeneratedC'),
    "hsv_casadi.core.linearize": ('LinearModel', 'Mode'),
    "hsv_casadi.core.model": ('VehicleModel',),
    "hsv_casadi.core.output_folder": ('OutputReport', '_Plan'),
    "hsv_casadi.core.params": ('AeroCoefficients', 'VehicleParams'),
    "hsv_casadi.core.registry": ('ControllerEntry',),
    "hsv_casadi.core.uncertain": ('UncertainParameter',),
    "hsv_casadi.core.validation": ('Interval',),
    "hsv_casadi.export.fmu": ('FmuModel', 'Variable'),
    "sims.campaign.orchestrate": ('CampaignOutcome',),
    "sims.campaign.spec": ('CampaignSpec',),
    "sims.campaign.storage": ('Campaign',),
    "sims.closed_loop": ('RunResult', '_Accumulator'),
    "sims.driver": ('FlightLibrary',),
    "sims.exogenous": ('PiecewiseConstant', 'RunInputs'),
    "sims.scenario_files": ('KappaSchedule', 'Scenario'),
    "sims.scenarios": ('ScenarioResult', 'SimulationOptions'),
    "sims.study": ('Study',),
    "sims.uncertainty": ('UncertaintySettings',),
    "trim.solver": ('TrimPoint',),
    "trim.trim_map": ('TrimMap',),
}


def test_every_dataclass_is_frozen_or_named_as_mutable_with_its_reason():
    found = project_dataclasses()
    frozen = {f"{m}.{c}" for m, classes in FROZEN.items() for c in classes}
    assert set(found) == frozen | set(MUTABLE)
    assert sorted(n for n, cls in found.items() if not cls.__dataclass_params__.frozen) == sorted(MUTABLE)


@pytest.mark.parametrize("module", sorted(FROZEN))
def test_the_frozen_dataclasses_refuse_assignment(module):
    mod = importlib.import_module(module)
    for name in FROZEN[module]:
        cls = getattr(mod, name)
        assert cls.__dataclass_params__.frozen, name
        field = dataclasses.fields(cls)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            object.__new__(cls).__setattr__(field, None)
