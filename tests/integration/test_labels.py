"""Labels that say what they mean (issue 18, item 5), checked on the text the commands print and on the
plots they write: no "0.0 km/h slower", a saving or a loss of regeneration reads as what it is, the units
on an axis are those of the values drawn, a fit that makes the validation worse says so, and a forward
check that contradicts a fit refuses it.

Only the CLI (`twin.cli.main`) and the top-level API are used, so that modules can move."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.cli import main

ROOT = Path(__file__).resolve().parents[2]
MEASURED = str(ROOT / "models" / "van" / "examples" / "measured_nedc.csv")


def _run(capsys, argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def validate_json(tmp_path_factory) -> dict:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["validate", MEASURED, "--json"]) == 0
    return json.loads(buf.getvalue())["runs"][0]


def test_validate_warning_names_no_zero_deficit(capsys):
    """The backward model drives a measured trace as given: it is short of power on it, never "0.0 km/h
    slower"; the warning says what it is short of."""
    code, out, _ = _run(capsys, ["validate", MEASURED])
    assert code == 0
    warnings = [line for line in out.splitlines() if "model warning" in line]
    assert warnings, out
    for w in warnings:
        assert not re.search(r"\b0\.0 km/h\b", w) and " 0 m less" not in w, w
    assert any("short of what the measured_nedc trace asks" in w and "kW more than it has" in w for w in warnings)


def test_validate_regeneration_sign_says_more_or_less(capsys, validate_json):
    """+ means the model has more of a quantity than the test, - less, regeneration and braking by size."""
    code, out, _ = _run(capsys, ["validate", MEASURED])
    assert code == 0
    assert "+ the model has more of it than the test, - less" in out
    energy = validate_json["energy"]
    for key, label in (("battery_regen_wh", "battery regeneration [Wh]"), ("wheel_negative_wh", "wheel negative [Wh]"),
                       ("battery_discharge_wh", "battery discharge [Wh]")):
        e = energy[key]
        more = abs(e["model"]) > abs(e["test"])
        assert (e["diff_pct"] > 0) is more, (key, e)
        # an independent figure: the sizes' relative difference
        assert e["diff_pct"] == pytest.approx(100 * (abs(e["model"]) - abs(e["test"])) / abs(e["test"]), rel=1e-12)
        line = next(x for x in out.splitlines() if x.strip().startswith("whole run") and label in x)
        assert line.rstrip().endswith(f"{e['diff_pct']:+.2f} %"), line
    # the shipped example: the backward model regenerates less than the (forward-made) test
    assert energy["battery_regen_wh"]["diff_pct"] < 0


def test_grades_column_says_cannot_follow_not_worse(capsys):
    code, out, _ = _run(capsys, ["grades", "--profiles", "3", "--fr", "4.3,3.54", "--cycle", "nedc", "--seed", "1"])
    assert code == 0
    assert "worse than flat" not in out
    header = next(x for x in out.splitlines() if x.startswith("final ratio"))
    assert header.rstrip().endswith("cannot follow longer than flat")
    assert "runs in which it cannot follow for more seconds than on the flat road" in out
    assert re.search(r"saving 3\.54 vs 4\.3 \(> 0: 3\.54 uses less\): ", out)


def test_plot_axes_name_the_units_of_their_values(tmp_path, monkeypatch, capsys):
    """Every y label of the validation and calibration plots is words and a unit; the battery power drawn is
    in kW (the issue's example: `twin calibrate --plots` labelled it `battery_power_w [kW]`)."""
    import matplotlib.figure

    seen: list[tuple[str, list[tuple[str, float]]]] = []
    original = matplotlib.figure.Figure.savefig

    def record(fig, fname, *a, **k):  # noqa: ANN001, ANN202
        rows = []
        for ax in fig.axes:
            ys = [float(np.nanmax(np.abs(line.get_ydata()))) for line in ax.get_lines() if len(line.get_ydata()) > 2]
            rows.append((ax.get_ylabel(), max(ys) if ys else 0.0))
        seen.append((fig.axes[0].get_title() if fig.axes else "", rows))  # files are written under temporary names
        return original(fig, fname, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)
    code, _, err = _run(capsys, ["validate", MEASURED, "--out", str(tmp_path / "val")])
    assert code == 0, err
    code, _, err = _run(capsys, ["calibrate", MEASURED, "--fit", "road_load.f2_n_per_mps2",
                                 "--plots", str(tmp_path / "fit")])
    assert code == 0, err
    labels = [(name, label, peak) for name, rows in seen for label, peak in rows if label]
    assert any("before and after the fit" in name for name, _, _ in labels), [n for n, _ in seen]
    assert labels
    for name, label, peak in labels:
        assert not re.search(r"_(w|a|n|kw)\b", label), (name, label)  # no column names with a unit suffix
        assert re.search(r"\[[^\]]+\]", label), (name, label)
    power = [(n, peak) for n, label, peak in labels if label.startswith("battery power [kW]")]
    assert any("before and after the fit" in n for n, _ in power) and any("test vs model" in n for n, _ in power), power
    # the example's battery power peaks at tens of kW: drawn in W it would read thousands
    assert all(5.0 < peak < 100.0 for _, peak in power), power


def test_calibrate_says_when_the_fit_made_the_validation_worse(capsys, tmp_path):
    """Fitting the mass alone to the example run moves its net-energy error from -1.01 % to -1.24 %: the fit
    says so as a warning (and in the file's header)."""
    out = tmp_path / "fit.yaml"
    code, text, err = _run(capsys, ["calibrate", MEASURED, "--fit", "vehicle.mass_kg", "--out", str(out)])
    assert code == 0, err
    line = next(x for x in text.splitlines() if "the fit made the validation" in x)
    before, after = (float(v) for v in re.findall(r"([+-]\d+\.\d+) %", line))
    assert abs(after) > abs(before)
    assert line.startswith("warning: the fit made the validation worse on measured_nedc")
    assert "the fit made the validation worse" in out.read_text()
    code, text, err = _run(capsys, ["calibrate", MEASURED, "--fit", "road_load.f2_n_per_mps2"])
    assert code == 0, err
    line = next(x for x in text.splitlines() if "the fit made the validation" in x)
    before, after = (float(v) for v in re.findall(r"([+-]\d+\.\d+) %", line))
    assert abs(after) < abs(before) and line.startswith("the fit made the validation better on measured_nedc")


def test_forward_run_explains_its_warnings():
    """The README's first command: the van cannot follow NEDC's 120 km/h, and the GTR 15 failures that
    follow say they come from there (with the seconds it cannot follow taken as driven the drive quality
    passes)."""
    p = twin.load_vehicle(overrides=["driveline.final_drive_ratio=4.3"])
    res, = twin.run("dyno", "nedc", p, model="forward")
    s = res.summary
    w = s["warnings"]
    assert len(w) == 3, w
    assert w[0].startswith("the van cannot follow the nedc trace") and "no driver can make up" in w[0]
    assert "GTR 15 tolerance" in w[1] and "it is the van's power, not the driver" in w[1]
    assert w[2].startswith("drive quality fails GTR 15") and "passes: the failure is the van's power" in w[2]
    own = s["forward"]["drive_quality"]["where_it_can_follow"]
    assert own["pass"] and -2.0 < own["IWR_pct"] < 4.0 and own["RMSSE_kmh"] < 1.3
    # an independent figure: the RMS speed error over the control steps it can follow is below 1.3 km/h
    df = res.timeseries
    ok = ~df["infeasible"].to_numpy(bool)
    err_kmh = (df["speed_ref_mps"] - df["speed_mps"]).to_numpy()[ok] * 3.6
    assert float(np.sqrt(np.mean(err_kmh ** 2))) < 1.3
    ev = s["forward"]["trace"]["behind_events"]
    assert sum(e["cannot_follow_s"] for e in ev) == pytest.approx(s["forward"]["trace"]["time_outside_tolerance_s"],
                                                                  abs=0.1)
