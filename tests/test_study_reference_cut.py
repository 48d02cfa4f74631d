"""The study reference (README "Study file reference") shows a default of up to 60 characters whole and cuts a
longer one to 57 + "...", so that no table cell is wider than 60 characters."""
import re

import pytest

import sims.study as study


@pytest.mark.parametrize("length, shown", [(59, "x" * 59), (60, "x" * 60), (61, "x" * 57 + "..."),
                                           (200, "x" * 57 + "...")], ids=["59", "60", "61", "200"])
def test_a_default_of_60_characters_is_shown_whole_and_a_longer_one_cut_to_60(monkeypatch, length, shown):
    monkeypatch.setattr(study, "value_text", lambda value: "x" * length)
    cells = re.findall(r"^\| `[^`]+` \| `([^`]*)` \|", study.reference_markdown(), re.M)
    assert len(cells) > 50 and set(cells) == {shown}
