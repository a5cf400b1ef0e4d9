"""Measured-run files: reading, units, dropouts, sidecar; every bad input one line, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.errors import TwinInputError
from twin.lab.measured import read_measured

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "models" / "van" / "examples" / "measured_nedc.csv"


def make_columns(n: int = 300, rate_hz: float = 10.0) -> dict[str, np.ndarray]:
    """A consistent 30-s run: speed up and down, V I = P, traction with positive current."""
    t = np.arange(n) / rate_hz
    v_kmh = 40.0 + 20.0 * np.sin(2 * np.pi * t / 30.0)
    p_w = 8000.0 * np.cos(2 * np.pi * t / 30.0) + 1500.0
    u_v = 130.0 - 0.002 * p_w
    return {"time_s": t, "speed_kmh": v_kmh, "battery_voltage_v": u_v, "battery_current_a": p_w / u_v,
            "battery_power_w": p_w, "wheel_power_w": 0.85 * p_w}


def write(path: Path, cols: dict[str, np.ndarray], rename: dict[str, str] | None = None,
          blank: dict[str, slice] | None = None, raw: dict[tuple[str, int], str] | None = None) -> Path:
    names = list(cols)
    rows = [[f"{cols[c][k]:.6f}" for c in names] for k in range(len(next(iter(cols.values()))))]
    for c, sl in (blank or {}).items():
        for r in rows[sl]:
            r[names.index(c)] = ""
    for (c, k), text in (raw or {}).items():
        rows[k][names.index(c)] = text
    header = [(rename or {}).get(c, c) for c in names]
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return path


def test_example_file_reads_with_dropout_and_phases():
    run = read_measured(EXAMPLE)
    assert run.duration_s == pytest.approx(1179.5)
    assert 1.0 / run.step_s == pytest.approx(2.0)
    assert set(run.channels) >= {"battery_voltage_v", "battery_current_a", "wheel_power_w", "soc", "gear"}
    # the generator blanked the current over 300 <= t < 301 s: two samples at 2 Hz, one second
    assert run.dropouts == {"battery_current_a": {"samples": 2, "seconds": 1.0, "stretches": 1}}
    assert np.isnan(run.channels["battery_current_a"][600:602]).all()  # kept as NaN, not interpolated
    assert set(run.phase) == {"ECE", "EUDC"}  # from the sidecar's cycle: nedc
    assert run.phase[int(np.searchsorted(run.time_s, 780.5))] == "EUDC"
    assert "vehicle.mass_kg=1370.0" in run.overrides() and "driveline.final_drive_ratio=4.3" in run.overrides()


def test_units_and_channel_names(tmp_path):
    cols = make_columns()
    cols["battery_power_kw"] = cols.pop("battery_power_w") / 1000.0
    side = tmp_path / "run.yaml"
    side.write_text("channels: {U_BATT: battery_voltage_v, SPD: speed_kmh}\nsigns: {battery_current: charge_positive}\n")
    cols["battery_current_a"] = -cols["battery_current_a"]  # the DAQ logs charge as positive
    write(tmp_path / "run.csv", cols, rename={"battery_voltage_v": "U_BATT", "speed_kmh": "SPD"})
    run = read_measured(tmp_path / "run.csv")
    ref = make_columns()
    np.testing.assert_allclose(run.speed_mps, ref["speed_kmh"] / 3.6, rtol=1e-6)
    np.testing.assert_allclose(run.channels["battery_power_w"], ref["battery_power_w"], rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(run.channels["battery_current_a"], ref["battery_current_a"], rtol=1e-5, atol=1e-5)


def test_prescribed_table_from_logged_gears(tmp_path):
    cols = make_columns()
    g = np.ones(300)
    g[100:105] = 0  # a 0.5-s shift in neutral between 1st and 2nd
    g[105:] = 2
    cols["gear"] = g
    write(tmp_path / "g.csv", cols)
    tab = read_measured(tmp_path / "g.csv").gear_table()
    # the change is put at the middle of the neutral stretch, as the R83 tables put it
    assert list(tab.at([9.9, 10.2, 10.3, 12.0])) == [1, 1, 2, 2]
    assert tab.shift_windows([10.1])[0] and not tab.shift_windows([12.0])[0]


BAD = {
    "missing speed": (lambda c: c.pop("speed_kmh"), {}, "missing driven-speed column"),
    "missing time": (lambda c: c.pop("time_s"), {}, "missing time column"),
    "duplicate time": (lambda c: c["time_s"].__setitem__(50, c["time_s"][49]), {}, "duplicate time"),
    "time backwards": (lambda c: c["time_s"].__setitem__(50, c["time_s"][48]), {}, "time goes backwards"),
    "NaN stretch": (None, {"blank": {"battery_current_a": slice(100, 115)}}, "NaN stretch of 1.5 s"),
    "NaN in speed": (None, {"blank": {"speed_kmh": slice(40, 41)}}, "may have no dropouts"),
    "current sign vs power": (lambda c: c.__setitem__("battery_current_a", -c["battery_current_a"]), {},
                              "opposite sign of battery_power_w"),
    "current sign vs wheel": (lambda c: (c.pop("battery_power_w"), c.pop("battery_voltage_v"),
                                         c.__setitem__("battery_current_a", -c["battery_current_a"])), {},
                              "negative where the wheels take power"),
    "power vs V x I": (lambda c: c.__setitem__("battery_power_w", 1.5 * c["battery_power_w"]), {},
                       "differs from battery_voltage_v x battery_current_a"),
    "unknown unit": (None, {"rename": {"speed_kmh": "speed_mph"}}, "unit 'mph' not understood"),
    "no unit": (None, {"rename": {"battery_current_a": "battery_current"}}, "carries no unit"),
    "text in a cell": (None, {"raw": {("battery_voltage_v", 7): "12,5V"}}, "has 7 fields"),
    "non-numeric": (None, {"raw": {("battery_voltage_v", 7): "high"}}, "non-numeric value 'high'"),
    "too short": (lambda c: [c.__setitem__(k, x[:90]) for k, x in list(c.items())], {}, "at least 10 s"),
    "rate too high": (lambda c: c.__setitem__("time_s", c["time_s"] / 50.0), {}, "outside 1-100 Hz"),
    "gap in the log": (lambda c: c["time_s"].__setitem__(slice(150, None), c["time_s"][150:] + 3.0), {},
                       "gap of 3.1 s"),
}
SIDECAR_BAD = {
    "rate contradicts": ("sample_rate_hz: 50\n", "contradicts the CSV (10 Hz)"),
    "duration contradicts": ("duration_s: 120\n", "duration_s 120 contradicts"),
    "ratio vs overrides": ("final_ratio: 3.54\noverrides: [driveline.final_drive_ratio=4.3]\n",
                           "final_ratio 3.54 contradicts overrides"),
    "missing DAQ channel": ("channels: {I_BAT: battery_current_a}\n", "does not have"),
    "unknown key": ("final_ration: 4.3\n", "unknown key(s) final_ration"),
    "bad sign word": ("signs: {battery_current: positive}\n", "bad sign convention"),
    # the hardened YAML reader (issue 23): the sidecar is read as the parameter files are
    "billion laughs": ("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
                       "final_ratio: [*b, *b, *b, *b, *b, *b, *b, *b, *b]\n", "anchors (&name) are not allowed"),
    "an alias": ("final_ratio: *r\n", "aliases (*name) are not allowed"),
    "a key twice": ("final_ratio: 4.3\nfinal_ratio: 3.54\n", "key 'final_ratio' is given twice"),
    "a 401-digit integer": (f"test_mass_kg: {'9' * 401}\n", "has 401 digits"),
    "a 5001-digit integer": (f"final_ratio: {'1' * 5001}\n", "has 5001 digits"),
    "a number as key": ("4.3: final_ratio\n", "must be a name (text)"),
}


def _assert_rejected(capsys, tmp_path, csv_path, needle):
    out = tmp_path / "out"
    code = main(["validate", str(csv_path), "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("twin: error: "), err
    assert needle in err, err
    assert not out.exists()


@pytest.mark.parametrize("case", list(BAD))
def test_bad_csv_one_line_exit_2_nothing_written(case, tmp_path, capsys):
    change, kw, needle = BAD[case]
    cols = make_columns()
    if change is not None:
        change(cols)
    _assert_rejected(capsys, tmp_path, write(tmp_path / "bad.csv", cols, **kw), needle)


@pytest.mark.parametrize("case", list(SIDECAR_BAD))
def test_sidecar_contradicting_csv(case, tmp_path, capsys):
    text, needle = SIDECAR_BAD[case]
    path = write(tmp_path / "bad.csv", make_columns())
    (tmp_path / "bad.yaml").write_text(text)
    _assert_rejected(capsys, tmp_path, path, needle)


def test_short_dropout_is_accepted_and_reported(tmp_path):
    path = write(tmp_path / "ok.csv", make_columns(), blank={"wheel_power_w": slice(10, 13)})
    run = read_measured(path)
    assert run.dropouts["wheel_power_w"]["samples"] == 3
    assert run.dropouts["wheel_power_w"]["seconds"] == pytest.approx(0.3)


def test_missing_file_is_input_error(tmp_path):
    with pytest.raises(TwinInputError, match="file not found"):
        read_measured(tmp_path / "nope.csv")


def test_a_measured_csv_too_large_is_refused_before_it_is_parsed(tmp_path, capsys, monkeypatch):
    """Size, then line count, before any parsing (issue 23): one line through `twin validate`, exit 2, nothing
    written. The line count is the real limit (500 000 samples + 10 000 other lines); the byte limit is
    lowered here so that the test writes a small file."""
    from twin.lab import measured
    from twin.limits import MAX_CSV_EXTRA_LINES, MAX_CYCLE_ROWS

    many = tmp_path / "many.csv"
    with many.open("w") as fh:
        fh.write("time_s,speed_kmh\n")
        fh.write("0.1,0\n" * (MAX_CYCLE_ROWS + MAX_CSV_EXTRA_LINES + 1))
    _assert_rejected(capsys, tmp_path, many, f"more than {MAX_CYCLE_ROWS + MAX_CSV_EXTRA_LINES} lines")
    big = write(tmp_path / "big.csv", make_columns())
    monkeypatch.setattr(measured, "MAX_MEASURED_FILE_BYTES", big.stat().st_size - 1)
    _assert_rejected(capsys, tmp_path, big, "MB a measured run may have")
    monkeypatch.setattr(measured, "MAX_MEASURED_FILE_BYTES", big.stat().st_size)
    assert read_measured(big).duration_s > 0  # at the limit: read
