"""Unit tests for twin.cycles.

Expected figures come from the regulations (UN GTR 15 Annex 1 for WLTC, UN ECE
R83 Annex 4a for NEDC) as tabulated in twin/data/cycles/README.md, not from the
code's own output.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twin.cycles import BUILTIN_CYCLES, CYCLE_ALIASES, Cycle, list_cycles, load_cycle
from twin.errors import TwinInputError

KMH = 1.0 / 3.6


def _write(tmp_path: Path, text: str, name: str = "cycle.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------- builtin cycles
@pytest.mark.parametrize(
    ("name", "duration_s", "distance_km"),
    [
        ("nedc", 1180.0, 11.013),
        ("wltc1", 1611.0, 11.428),
        ("wltc2", 1800.0, 22.649),
        ("wltc3a", 1800.0, 23.194),
        ("wltc3b", 1800.0, 23.266),
    ],
)
def test_builtin_duration_and_distance(name: str, duration_s: float, distance_km: float) -> None:
    cycle = load_cycle(name)
    assert cycle.duration_s == pytest.approx(duration_s, abs=1e-9)
    assert cycle.distance_m / 1000.0 == pytest.approx(distance_km, rel=1e-3)
    assert cycle.mean_speed_mps == pytest.approx(distance_km * 1000.0 / duration_s, rel=1e-3)
    assert cycle.source == f"builtin:{name}"


@pytest.mark.parametrize(("name", "v_max_kmh"), [("nedc", 120.0), ("wltc3b", 131.3), ("wltc2", 123.1)])
def test_builtin_max_speed(name: str, v_max_kmh: float) -> None:
    cycle = load_cycle(name)
    assert cycle.max_speed_mps * 3.6 == pytest.approx(v_max_kmh, abs=1e-6)
    assert float(cycle.speed_kph.max()) == pytest.approx(v_max_kmh, abs=1e-6)


def test_wltc3b_phase_distances() -> None:
    phases = load_cycle("wltc3b").phases()
    assert [p.label for p in phases] == ["Low", "Medium", "High", "Extra-High"]
    expected_km = [3.095, 4.756, 7.162, 8.254]
    for phase, km in zip(phases, expected_km):
        assert phase.distance_m / 1000.0 == pytest.approx(km, rel=2e-3), phase.label
    # GTR 15 phase durations 589 / 433 / 455 / 323 s, boundary second belongs to the ending phase.
    assert [(p.t_start_s, p.t_end_s) for p in phases] == [
        (0.0, 589.0), (589.0, 1022.0), (1022.0, 1477.0), (1477.0, 1800.0)
    ]


def test_nedc_and_class1_phases() -> None:
    nedc = load_cycle("nedc").phases()
    assert [(p.label, p.t_start_s, p.t_end_s) for p in nedc] == [("ECE", 0.0, 780.0), ("EUDC", 780.0, 1180.0)]
    assert nedc[1].distance_m / 1000.0 == pytest.approx(6.955, rel=1e-3)  # R83 EUDC
    class1 = load_cycle("wltc1").phases()
    assert [p.label for p in class1] == ["Low", "Medium", "Low"]
    assert class1[2].t_start_s == 1022.0 and class1[2].t_end_s == 1611.0


def test_alias_and_case_insensitive() -> None:
    assert CYCLE_ALIASES["wltc3"] == "wltc3b"
    assert load_cycle("wltc3") is load_cycle("WLTC3B")
    assert load_cycle("  NEDC ").name == "nedc"


def test_unknown_name_lists_valid_names() -> None:
    with pytest.raises(TwinInputError, match="unknown cycle") as info:
        load_cycle("ftp75")
    for name in list(BUILTIN_CYCLES) + ["wltc3"]:
        assert name in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(TwinInputError, match="not found"):
        load_cycle("/nonexistent/dir/cycle.csv")


def test_list_cycles() -> None:
    rows = {row["name"]: row for row in list_cycles()}
    assert set(rows) == {"nedc", "wltc1", "wltc2", "wltc3a", "wltc3b"}
    assert rows["wltc3b"]["aliases"] == ["wltc3"]
    assert rows["nedc"]["aliases"] == []
    assert rows["wltc2"]["distance_km"] == pytest.approx(22.649, rel=1e-3)
    assert rows["wltc2"]["max_speed_kmh"] == pytest.approx(123.1)
    assert rows["wltc3b"]["mean_speed_kmh"] == pytest.approx(46.5, abs=0.05)
    assert rows["nedc"]["phases"] == ["ECE", "EUDC"]
    assert set(rows["nedc"]) == {
        "name", "duration_s", "distance_km", "max_speed_kmh", "mean_speed_kmh", "phases", "aliases"
    }


def test_arrays_are_read_only() -> None:
    cycle = load_cycle("nedc")
    for arr in (cycle.time_s, cycle.speed_mps, cycle.grade, cycle.speed_kph):
        assert arr.dtype == np.float64
        with pytest.raises(ValueError):
            arr[0] = 1.0
    assert not cycle.grade.any()
    assert len(cycle.phase) == len(cycle.time_s)


# ------------------------------------------------------------ derived cycles
def test_resample_keeps_distance_and_phases() -> None:
    cycle = load_cycle("wltc3b")
    fine = cycle.resample(0.1)
    assert len(fine) == 18001
    assert np.allclose(np.diff(fine.time_s), 0.1)
    assert fine.time_s[-1] == 1800.0
    assert fine.distance_m == pytest.approx(cycle.distance_m, rel=1e-9)  # linear between samples
    assert fine.phase[5895] == "Low"  # t = 589.5 s: previous sample (589 s) is Low
    assert fine.phase[5900] == "Medium"  # t = 590 s
    coarse = cycle.resample(2.5)
    assert coarse.time_s[-1] == 1800.0 and coarse.time_s[1] == 2.5
    with pytest.raises(TwinInputError, match="resample step"):
        cycle.resample(0.0)


def test_with_grade() -> None:
    cycle = load_cycle("nedc")
    sloped = cycle.with_grade(0.05)
    assert np.all(sloped.grade == 0.05) and not cycle.grade.any()
    ramp = np.linspace(0.0, 0.1, len(cycle))
    assert np.array_equal(cycle.with_grade(ramp).grade, ramp)
    with pytest.raises(TwinInputError, match="samples"):
        cycle.with_grade([0.0, 0.1])
    with pytest.raises(TwinInputError, match="grade"):
        cycle.with_grade(1.5)


def test_direct_construction_validates() -> None:
    cycle = Cycle(name="x", time_s=[0.0, 1.0, 3.0], speed_mps=[0.0, 2.0, 0.0])
    assert cycle.distance_m == pytest.approx(3.0)  # 1 s * 1 m/s + 2 s * 1 m/s, non-uniform grid
    assert cycle.phases()[0].label == ""
    with pytest.raises(TwinInputError, match="strictly increasing"):
        Cycle(name="x", time_s=[0.0, 1.0, 1.0], speed_mps=[0.0, 1.0, 0.0])
    with pytest.raises(TwinInputError, match="negative speed"):
        Cycle(name="x", time_s=[0.0, 1.0], speed_mps=[0.0, -1.0])


# ------------------------------------------------------------------ user CSVs
def test_user_csv_kmh_and_mps_agree(tmp_path: Path) -> None:
    kmh = _write(tmp_path, "# a comment\ntime_s,speed_kmh,phase\n0,0,A\n1,36,A\n\n2.5,72,B\n4,0,B\n", "a.csv")
    mps = _write(tmp_path, "t_s,speed_mps,phase\n0,0,A\n1,10,A\n2.5,20,B\n4,0,B\n", "b.csv")
    a, b = load_cycle(kmh), load_cycle(str(mps))
    assert a.name == "a" and a.source == str(kmh)
    assert np.array_equal(a.time_s, b.time_s)
    assert np.allclose(a.speed_mps, b.speed_mps, rtol=1e-12, atol=0.0)
    assert a.phase == b.phase == ("A", "A", "B", "B")
    assert a.distance_m == pytest.approx(b.distance_m) == pytest.approx(5.0 + 22.5 + 15.0)
    assert not a.grade.any()


def test_user_csv_speed_kph_and_m_s(tmp_path: Path) -> None:
    a = load_cycle(_write(tmp_path, "time_s,speed_kph\n0,0\n1,3.6\n", "a.csv"))
    b = load_cycle(_write(tmp_path, "time_s,speed_m_s\n0,0\n1,1\n", "b.csv"))
    assert np.allclose(a.speed_mps, b.speed_mps)
    assert a.phase == ("", "")


def test_grade_columns(tmp_path: Path) -> None:
    pct = load_cycle(_write(tmp_path, "time_s,speed_kmh,grade_pct\n0,0,5\n1,10,-12.5\n", "p.csv"))
    assert np.allclose(pct.grade, [0.05, -0.125])
    frac = load_cycle(_write(tmp_path, "time_s,speed_kmh,grade\n0,0,0.05\n1,10,-0.125\n", "f.csv"))
    assert np.allclose(frac.grade, pct.grade)
    rad_text = f"time_s,speed_kmh,grade_rad\n0,0,{math.atan(0.05)}\n1,10,0\n"
    rad = load_cycle(_write(tmp_path, rad_text, "r.csv"))
    assert np.allclose(rad.grade, [0.05, 0.0])


BAD_CSVS = [
    ("empty", "", "empty"),
    ("comments only", "# nothing here\n\n", "empty"),
    ("header only", "time_s,speed_kmh\n", "no data rows"),
    ("one row", "time_s,speed_kmh\n0,0\n", "at least 2"),
    ("no time column", "time,speed_kmh\n0,0\n1,1\n", "missing time column"),
    ("no speed column", "time_s,speed\n0,0\n1,1\n", "missing speed column"),
    ("non-numeric", "time_s,speed_kmh\n0,0\n1,fast\n", "non-numeric"),
    ("empty cell", "time_s,speed_kmh\n0,0\n1,\n", "empty value"),
    ("NaN", "time_s,speed_kmh\n0,0\n1,nan\n", "NaN"),
    ("inf", "time_s,speed_kmh\n0,0\n1,inf\n", "infinite"),
    ("negative speed", "time_s,speed_kmh\n0,0\n1,-3\n", "negative speed"),
    ("negative time", "time_s,speed_kmh\n-1,0\n1,3\n", "negative time"),
    ("time repeats", "time_s,speed_kmh\n0,0\n1,1\n1,2\n", "strictly increasing"),
    ("time goes back", "time_s,speed_kmh\n0,0\n2,1\n1,2\n", "strictly increasing"),
    ("steep grade_pct", "time_s,speed_kmh,grade_pct\n0,0,0\n1,1,150\n", "grade limit"),
    ("steep grade", "time_s,speed_kmh,grade\n0,0,0\n1,1,-1.2\n", "grade limit"),
    ("steep grade_rad", "time_s,speed_kmh,grade_rad\n0,0,0\n1,1,1.0\n", "grade limit"),
    ("two speed columns", "time_s,speed_kmh,speed_mps\n0,0,0\n1,1,1\n", "more than one speed"),
    ("ragged row", "time_s,speed_kmh\n0,0\n1,1,7\n", "fields"),
]


@pytest.mark.parametrize(("case", "text", "word"), BAD_CSVS, ids=[c[0] for c in BAD_CSVS])
def test_bad_csv(tmp_path: Path, case: str, text: str, word: str) -> None:
    path = _write(tmp_path, text, "bad.csv")
    with pytest.raises(TwinInputError) as info:
        load_cycle(path)
    message = str(info.value)
    assert word in message, message
    assert "bad.csv" in message, message


def test_bad_csv_messages_give_line_and_columns(tmp_path: Path) -> None:
    path = _write(tmp_path, "# c\ntime_s,speed_kmh\n0,0\n1,1\n2,nan\n", "x.csv")
    with pytest.raises(TwinInputError, match=r"column 'speed_kmh' has a NaN at line 5"):
        load_cycle(path)
    path = _write(tmp_path, "seconds,kmh\n0,0\n1,1\n", "y.csv")
    with pytest.raises(TwinInputError) as info:
        load_cycle(path)
    assert "'seconds'" in str(info.value) and "time_s" in str(info.value) and "t_s" in str(info.value)


def test_unreadable_path(tmp_path: Path) -> None:
    with pytest.raises(TwinInputError, match="cannot read"):
        load_cycle(tmp_path)  # a directory
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"time_s,speed_kmh\n0,\xff\xfe\n")
    with pytest.raises(TwinInputError, match="cannot read"):
        load_cycle(binary)
