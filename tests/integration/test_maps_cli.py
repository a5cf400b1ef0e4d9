"""Motor maps through the command line: a bad map file is one line naming the file and the cell, exit 2,
nothing written; `twin sweep --maps` and `twin compare --maps` run over the shipped maps."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from twin.cli import main
from twin.studies import maps

ROOT = Path(__file__).resolve().parents[2]
HEADER = "speed_rad_s,torque_nm,loss_w"


def run_cli(capsys, *argv):  # noqa: ANN001, ANN201
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _grid(speeds=(0.0, 100.0, 400.0), torques=(-140.0, 0.0, 140.0),  # noqa: ANN001, ANN202
          loss=lambda s, t: 100.0 + s + abs(t)):
    return [f"{s!r},{t!r},{loss(s, t)!r}" for s in speeds for t in torques]


def _write(tmp: Path, rows: list[str]) -> Path:
    p = tmp / "bad_map.csv"
    p.write_text("# a map\n" + "\n".join([HEADER, *rows]) + "\n")
    return p


GOOD = _grid()
BAD_MAPS = {
    # the file's lines: 1 comment, 2 header, then rows from line 3 (speed 0: lines 3-5, 100: 6-8, 400: 9-11)
    "missing quadrant": (lambda: _grid(torques=(0.0, 70.0, 140.0)),
                         "missing quadrant: no generating (torque < 0) torques; the torque grid spans 0.0..140.0 N m"),
    "non-monotonic speed axis": (lambda: [*GOOD[3:6], *GOOD[:3], *GOOD[6:]],
                                 "line 6: speed 0.0 rad/s after 100.0 rad/s: the speed axis must increase"),
    "non-monotonic torque axis": (lambda: [GOOD[0], GOOD[2], GOOD[1], *GOOD[3:]],
                                  "line 5: torque 0.0 N m after 140.0 N m: the torque axis must increase"),
    "efficiency above 1": (lambda: [*GOOD[:8], "400.0,-140.0,-50.0", *GOOD[9:]],
                           "line 11: speed 400.0 rad/s, torque -140.0 N m: negative loss_w -50.0 W (an efficiency "
                           "above 1, outside (0, 1])"),
    "NaN": (lambda: [*GOOD[:4], "100.0,0.0,nan", *GOOD[5:]],
            "line 7: non-finite value 'nan' (NaN or inf) in column 'loss_w'"),
    "missing node": (lambda: [*GOOD[:5], *GOOD[6:]], "line 7: incomplete grid: no row for speed 100.0 rad/s, "
                                                      "torque 140.0 N m"),
    "other torques": (lambda: [*GOOD[:7], "400.0,70.0,1.0", GOOD[8]],
                      "line 10: incomplete grid: speed 400.0 rad/s has torque 70.0 N m where speed 0.0 rad/s has 0.0"),
}


def _assert_one_line(code, out, err, needle, path, out_path):  # noqa: ANN001
    assert code == 2, (out, err)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert str(path) in lines[0] and needle in lines[0], lines[0]
    assert not out_path.exists()
    assert not [p for p in out_path.parent.iterdir() if p.name.startswith(".")]  # no temporary left


COMMANDS = {
    "run": lambda out: ["run", "dyno", "--cycle", "nedc", "--model", "backward", "--out", str(out)],
    "sweep": lambda out: ["sweep", "--fr", "4.3", "--cycle", "nedc", "--out", str(out)],
    "report": lambda out: ["report", "--profiles", "2", "--maps", "none", "--out", str(out)],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_bad_map_file_one_line_exit_2_nothing_written(capsys, tmp_path, case, command):
    rows, needle = BAD_MAPS[case]
    path = _write(tmp_path, rows())
    out = tmp_path / ("out.html" if command == "report" else "out")
    code, o, err = run_cli(capsys, *COMMANDS[command](out), "--set", f"motor.map_file={path}")
    _assert_one_line(code, o, err, needle, path, out)


def test_map_over_the_size_limits(capsys, tmp_path, monkeypatch):
    from twin import limits

    path = _write(tmp_path, GOOD)
    out = tmp_path / "out"
    monkeypatch.setattr(limits, "MAX_MAP_NODES", 8)
    code, o, err = run_cli(capsys, *COMMANDS["sweep"](out), "--set", f"motor.map_file={path}")
    _assert_one_line(code, o, err, "line 11: more than 8 grid nodes, the limit (twin.limits.MAX_MAP_NODES)", path, out)
    monkeypatch.setattr(limits, "MAX_MAP_FILE_BYTES", 50)
    code, o, err = run_cli(capsys, *COMMANDS["run"](out), "--set", f"motor.map_file={path}")
    _assert_one_line(code, o, err, "more than the limit of 50 (twin.limits.MAX_MAP_FILE_BYTES)", path, out)


def test_the_good_grid_runs(capsys, tmp_path):
    """The baseline the bad cases mutate is a map the twin runs with."""
    path = _write(tmp_path, GOOD)
    code, o, err = run_cli(capsys, "run", "dyno", "--cycle", "nedc", "--model", "backward", "--json",
                           "--set", f"motor.map_file={path}")
    assert code == 0, err
    assert json.loads(o)["losses_wh"]["motor"] > 0.0


def test_unknown_map_name(capsys, tmp_path):
    out = tmp_path / "out"
    code, o, err = run_cli(capsys, "sweep", "--fr", "4.3", "--cycle", "nedc", "--maps", "mc_ac25,mc_nope",
                           "--out", str(out))
    assert code == 2 and "unknown map 'mc_nope'" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_sweep_over_all_maps(capsys, tmp_path):
    out = tmp_path / "sw"
    code, text, err = run_cli(capsys, "sweep", "--fr", "4.3,3.54", "--cycle", "nedc,wltc1", "--maps", "all",
                              "--out", str(out))
    assert code == 0, err
    assert "saving of 3.54 over 4.3 per motor map" in text
    res = json.loads((out / "sweep.json").read_text())
    assert list(res["maps"]) == ["loss-model", "mc_ac25", "mc_ac30", "mc_ac83"]
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert len(rows) == 4 * 2 * 2 and rows[0]["map"] == "loss-model"
    # the band in the JSON is the one computed from the CSV's own numbers (10 digits there: 1e-6 points)
    e = {(r["map"], r["cycle"], float(r["fr"])): float(r["energy_battery_terminal_net_wh"]) for r in rows}
    for c in ("nedc", "wltc1"):
        pct = {m: 100.0 * (e[(m, c, 4.3)] - e[(m, c, 3.54)]) / e[(m, c, 3.54)] for m in res["maps"]}
        b = res["band"]["cycles"][c]
        lo = min((v, m) for m, v in pct.items() if m != "loss-model")
        assert b["low"]["map"] == lo[1] and b["low"]["saving_pct"] == pytest.approx(lo[0], abs=1e-6)
        assert b["loss_model_pct"] == pytest.approx(pct["loss-model"], abs=1e-6)
        assert f"{b['low']['saving_pct']:+.2f} % ({b['low']['map']})" in text
    assert (out / "sweep.png").stat().st_size > 0


def test_compare_over_two_maps(capsys, tmp_path):
    """`twin compare --maps`: one row per map, and each map's row is that map's own compare run."""
    from twin.config import load_vehicle
    from twin.cycles import Cycle, load_cycle
    from twin.studies.compare import run_compare

    import numpy as np

    t = np.arange(0.0, 61.0)
    v = np.minimum(np.minimum(t, 60.0 - t) * 0.8, 15.0)  # 60 s: up at 0.8 m/s2, 15 m/s, down again
    cyc_path = tmp_path / "tri.csv"
    cyc_path.write_text("time_s,speed_kmh\n" + "\n".join(f"{a:g},{b * 3.6:.6g}" for a, b in zip(t, v)) + "\n")
    out = tmp_path / "cmp"
    code, text, err = run_cli(capsys, "compare", "--cycle", str(cyc_path), "--maps", "mc_ac25,mc_ac83",
                              "--out", str(out))
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO((out / "compare.csv").read_text())))
    assert [r["map"] for r in rows] == ["mc_ac25", "mc_ac83"]
    cyc: Cycle = load_cycle(cyc_path)
    one = run_compare(maps.with_map(load_vehicle(), "mc_ac83"), cyc, ROOT / "scenes" / "dyno.xml")
    assert float(rows[1]["difference_wh"]) == pytest.approx(one["difference_wh"], rel=1e-6, abs=1e-6)
    assert float(rows[0]["backward_wh"]) != pytest.approx(float(rows[1]["backward_wh"]), rel=1e-4)
    assert "forward - backward net battery energy per map" in text
