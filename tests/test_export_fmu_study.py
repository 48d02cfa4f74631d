"""``hsv export-fmu`` takes its initial trim, command file, stop time, vehicle and controller from a study
(``--study FILE`` or ``--scenario NAME``), as ``hsv simulate`` does: the export receives the study's scenario and
options (stubbed: nothing is built)."""
import pytest

import hsv_casadi.export.fmu
from hsv_casadi.cli import main

from .test_flag_wiring import _captured


@pytest.mark.parametrize("flags, expected", [
    (["--scenario", "paper-case1"], dict(name="paper-case1", controller="l1", duration=800.0)),
    (["--scenario", "envelope-sweep"], dict(name="envelope-sweep", controller="l1-scheduled", duration=950.0)),
    (["--study", "STUDY"], dict(name="mine", controller="baseline", duration=12.5)),
])
def test_a_study_given_to_export_fmu_reaches_the_export(flags, expected, monkeypatch, tmp_path, capsys):
    study = tmp_path / "mine.toml"
    study.write_text('[scenario]\nname = "mine"\nduration = 12.5\n[controller]\nkind = "baseline"\n')
    calls = _captured(monkeypatch, hsv_casadi.export.fmu, "export_fmus")
    argv = [str(study) if f == "STUDY" else f for f in flags]
    assert main(["export-fmu", "--out", str(tmp_path / "fmu"), *argv]) == 130, capsys.readouterr().err
    (_, scenario, options), _ = calls[0]
    got = dict(name=scenario.name, controller=options.controller_kind, duration=scenario.duration)
    assert got == expected
