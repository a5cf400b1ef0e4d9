"""The one unit-header CSV reader (`twin.cycles.unit_csv`) that cycle files and measured runs share."""

from __future__ import annotations

import math

import pytest

from twin.cycles.unit_csv import parse_number, read_unit_table
from twin.errors import TwinInputError

WHERE = "file 'x.csv'"


def test_header_rows_and_line_numbers() -> None:
    text = "\ufeff# a comment\n\nTime_S , Speed_kmh\n0,1\n# another\n1,2\n\n2,3\n"
    t = read_unit_table(text.splitlines(keepends=True), WHERE)
    assert t.header == ["time_s", "speed_kmh"] and t.header_line == 3
    assert t.rows == [(4, ["0", "1"]), (6, ["1", "2"]), (8, ["2", "3"])]


def test_renaming_before_the_duplicate_check() -> None:
    lines = ["v_daq,speed_kmh,t\n", "1,2,0\n"]
    t = read_unit_table(lines, WHERE, rename={"t": "time_s"}, rename_source="the sidecar")
    assert t.header == ["v_daq", "speed_kmh", "time_s"]
    with pytest.raises(TwinInputError, match=r"duplicate column\(s\) in header: speed_kmh \(after the sidecar's"):
        read_unit_table(lines, WHERE, rename={"v_daq": "speed_kmh"}, rename_source="the sidecar")
    with pytest.raises(TwinInputError, match="the sidecar maps column"):
        read_unit_table(lines, WHERE, rename={"nope": "time_s"}, rename_source="the sidecar")


@pytest.mark.parametrize("text, kwargs, match", [
    ("", {}, "file is empty"),
    ("# only\n\n", {}, "file is empty"),
    ("a,a\n1,2\n", {}, r"duplicate column\(s\) in header: a$"),
    ("a,b\n1,2,3\n", {}, "line 2 has 3 fields but the header \\(line 1\\) has 2"),
    ("a,b\n1,2\n3,4\n5,6\n", {"max_rows": 2}, "more than 2 samples"),
])
def test_every_problem_is_one_error_naming_the_file(text: str, kwargs: dict, match: str) -> None:
    with pytest.raises(TwinInputError, match=match) as err:
        read_unit_table(text.splitlines(keepends=True), WHERE, **kwargs)
    assert str(err.value).startswith(WHERE) and "\n" not in str(err.value)


def test_numbers() -> None:
    assert parse_number(" 2.5 ", "a", 3, WHERE) == 2.5
    assert math.isnan(parse_number("", "a", 3, WHERE, missing_ok=True))
    assert math.isnan(parse_number("NaN", "a", 3, WHERE, missing_ok=True))
    for cell, match in (("", "empty value at line 3"), ("x", "non-numeric value 'x' at line 3"), ("nan", "a NaN"),
                        ("inf", "infinite value")):
        with pytest.raises(TwinInputError, match=match):
            parse_number(cell, "a", 3, WHERE)
    with pytest.raises(TwinInputError, match="infinite"):
        parse_number("-inf", "a", 3, WHERE, missing_ok=True)


def test_cycles_and_measured_runs_read_with_it() -> None:
    """Both readers import it (the walker of test_structure_imports), so a format rule has one home."""
    from tests.unit.test_structure_imports import import_graph

    graph = import_graph()
    assert "twin.cycles.unit_csv" in graph["twin.lab.measured"] and "twin.cycles.unit_csv" in graph["twin.cycles.traces"]
