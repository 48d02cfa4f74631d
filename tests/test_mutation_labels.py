"""The mutation tool's fixed inputs still match the code: every equivalence label names a drawn candidate (same
file, line and edit) with a proof, and every hand-written mutant's snippet is found exactly once."""
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tools():
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import mutate  # noqa: PLC0415
        import mutate_gen  # noqa: PLC0415
        yield mutate, mutate_gen
    finally:
        sys.path.remove(str(ROOT / "tools"))


def test_every_equivalence_label_matches_a_candidate_and_carries_a_proof(tools):
    mutate, mutate_gen = tools
    by_id = {c.id: c for c in mutate_gen.candidates(ROOT, read=mutate._gen_source)}
    labels = json.loads((ROOT / "tools" / "mutants_equivalent.json").read_text())
    assert labels
    for mutant_id, label in labels.items():
        c = by_id.get(mutant_id)
        assert c is not None, f"{mutant_id}: no such candidate (the code moved: relabel it)"
        assert (c.file, c.line, c.old, c.new) == (label["file"], label["line"], label["old"], label["new"]), mutant_id
        assert len(label["proof"]) > 80, mutant_id


def test_every_hand_written_mutant_matches_the_code(tools):
    mutate, _ = tools
    assert mutate.check_mutants(mutate.MUTANTS) == []
