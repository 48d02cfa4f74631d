"""``runs.csv`` cells (sims/campaign/table.py): a number round-trips exactly (its repr), a missing or non-finite one
is an empty cell, text and integers as they are; RFC 4180 quoting and a header of the field names."""
import csv
import io
import math

from sims.campaign.table import table_csv


def test_numbers_round_trip_exactly_and_missing_or_non_finite_values_are_empty_cells():
    fields = [{"name": n} for n in ("run", "label", "seed", "x", "y")]
    rows = [{"run": 0, "label": "a, b", "seed": 7, "x": 0.1 + 0.2, "y": -1e-300},
            {"run": 1, "label": 'say "hi"', "seed": None, "x": math.nan, "y": math.inf},
            {"run": 2, "label": "", "seed": 0, "x": -math.inf, "y": 3.0}]
    text = table_csv(fields, rows)
    assert text.endswith("\n") and "\r" not in text
    parsed = list(csv.reader(io.StringIO(text)))
    assert parsed == [["run", "label", "seed", "x", "y"],
                      ["0", "a, b", "7", "0.30000000000000004", "-1e-300"],
                      ["1", 'say "hi"', "", "", ""],
                      ["2", "", "0", "", "3.0"]]
    assert float(parsed[1][3]) == 0.1 + 0.2  # the repr: every bit of the double
