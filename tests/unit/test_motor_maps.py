"""The measured motor maps (models/van/maps/): each reproduces its source's efficiency after the stated scaling,
the converter rebuilds the shipped files, a bad source is one line; selecting a map changes results; the band."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.errors import TwinInputError
from twin.physics.motor import MotorMap

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT / "models" / "van" / "maps"
CONVERT = MAPS / "convert.py"
SOURCES = ("MC_AC25", "MC_AC30", "MC_AC83")


# ---- an independent reader of the source files (not the converter's) --------------------------------------------


def _numbers(block: str) -> list[list[float]]:
    """Rows of numbers of a MATLAB matrix body (comments already removed)."""
    rows = [[float(x) for x in line.replace(",", " ").split()] for line in block.replace(";", "\n").splitlines()]
    return [r for r in rows if r]


def _read_m(path: Path) -> dict[str, np.ndarray]:
    """Axes, efficiency table and max-torque curve of an MC_AC*.m file, read here on its own."""
    text = path.read_bytes().decode("latin-1").replace("\r\n", "\n")
    text = re.sub(r"\.\.\.[^\n]*\n", " ", "\n".join(line.split("%")[0] for line in text.split("\n")))

    def matrix(name: str) -> np.ndarray:
        m = re.search(rf"^\s*{name}\s*=\s*([0-9.]*)\*?\[(.*?)\]([^;\n]*);", text, flags=re.S | re.M)
        assert m, name
        factor, body, tail = m.groups()
        a = np.array(_numbers(body))
        if factor:
            a = a * float(factor)
        if "pi" in tail:  # rpm to rad/s, as the file writes it: *(2*pi)/60
            a = a * 2.0 * np.pi / 60.0
        return a

    eff = (matrix("inv_eta") * matrix("mot_eta")) if "mc_eff_map=inv_eta.*mot_eta" in text.replace(" ", "") \
        else matrix("mc_eff_map")
    return {"speed": matrix("mc_map_spd").ravel(), "torque": matrix("mc_map_trq").ravel(), "eff": eff,
            "max_torque": matrix("mc_max_trq").ravel()}


def _scaling(src: dict[str, np.ndarray], van_params) -> tuple[float, float]:  # noqa: ANN001
    """The rule of models/van/maps/README.md: peak torque and peak power of the source onto the van's."""
    m = van_params.motor
    t_src = src["max_torque"].max()
    p_src = (src["max_torque"] * src["speed"]).max()
    k_t = m.peak_torque_nm / t_src
    k_w = (m.peak_power_w / m.peak_torque_nm) / (p_src / t_src)
    return k_t, k_w


@pytest.mark.parametrize("name", SOURCES)
def test_shipped_map_reproduces_its_source_at_five_grid_points(name, van_params):
    """eta_map(k_w w, k_T T) = eta_source(w, T) at five measured nodes (speed > 0, torque > 0) spread over the
    grid, to 1e-12; and the generating quadrant mirrors the loss (the source's own assumption)."""
    src = _read_m(MAPS / f"{name}.m")
    k_t, k_w = _scaling(src, van_params)
    m = MotorMap.from_csv(MAPS / f"{name.lower()}.csv")
    i_pos = np.flatnonzero(src["speed"] > 0)
    j_pos = np.flatnonzero(src["torque"] > 0)
    picks = [(i_pos[0], j_pos[0]), (i_pos[len(i_pos) // 2], j_pos[len(j_pos) // 3]),
             (i_pos[-1], j_pos[-1]), (i_pos[1], j_pos[-2]), (i_pos[-2], j_pos[len(j_pos) // 2])]
    assert len(set(picks)) == 5
    for i, j in picks:
        w, t = src["speed"][i], src["torque"][j]
        eta = src["eff"][i, j]
        assert 0.0 < eta <= 1.0
        assert m.efficiency(k_w * w, k_t * t) == pytest.approx(eta, rel=1e-12), (name, w, t)
        loss = (1.0 / eta - 1.0) * (k_w * w) * (k_t * t)
        assert m.loss_w(k_w * w, -k_t * t) == pytest.approx(loss, rel=1e-12)
    # the van's envelope lands on the source's: peak torque and peak power
    assert k_t * src["max_torque"].max() == pytest.approx(van_params.motor.peak_torque_nm, rel=1e-12)
    assert k_t * k_w * (src["max_torque"] * src["speed"]).max() == pytest.approx(van_params.motor.peak_power_w,
                                                                                  rel=1e-12)


def test_the_copies_are_the_sources_byte_for_byte():
    """The .m files and the licence are the shared reference copies, unchanged (CRLF kept)."""
    ref = ROOT.parent / "shared" / "reference" / "motor-maps"
    if not ref.is_dir():
        pytest.skip("no shared/reference/motor-maps next to the checkout")
    for f in (*(f"{n}.m" for n in SOURCES), "ADVISOR-license.txt"):
        assert (MAPS / f).read_bytes() == (ref / f).read_bytes(), f


def test_converter_rebuilds_the_shipped_maps():
    r = subprocess.run([sys.executable, str(CONVERT), "--check"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("matches") == 3


def _convert(tmp: Path, edit) -> tuple[subprocess.CompletedProcess, Path]:  # noqa: ANN001
    src = tmp / "src"
    out = tmp / "out"
    src.mkdir()
    out.mkdir()
    for n in SOURCES:
        shutil.copy(MAPS / f"{n}.m", src / f"{n}.m")
    p = src / "MC_AC25.m"
    p.write_bytes(edit(p.read_bytes().decode("latin-1")).encode("latin-1"))
    r = subprocess.run([sys.executable, str(CONVERT), "--src-dir", str(src), "--out-dir", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    return r, out


_ROW2 = "0.72\t0.738\t0.755"  # start of the 1500 rpm row of MC_AC25's table
BAD_SOURCES = {
    "efficiency above 1": (lambda x: x.replace("0.8\t0.74\t0.1\t0.74\t0.8\t0.807", "0.8\t0.74\t0.1\t1.2\t0.8\t0.807"),
                           "mc_eff_map at speed 157.1 rad/s, torque 5 N m: efficiency 1.2 is outside (0, 1]"),
    "efficiency 0": (lambda x: x.replace("0.8\t0.74\t0.1\t0.74\t0.8\t0.807", "0.8\t0.74\t0.1\t0\t0.8\t0.807"),
                     "efficiency 0.0 is outside (0, 1]"),
    "NaN": (lambda x: x.replace(_ROW2, "0.72\tNaN\t0.755"), "mc_eff_map row 2, column 2: 'NaN' is not finite"),
    "speed axis back": (lambda x: x.replace("[0 1500 3000 4500", "[0 3000 1500 4500"),
                        "mc_map_spd entry 3 (157.1 rad/s) does not increase on entry 2 (314.2 rad/s)"),
    "table too small": (lambda x: x.replace("0.72\t0.826\t0.836\t0.845\t0.855\t0.886\t0.899\t0.885\t0.9\t0.897",
                                            "0.72"),
                        "row 6 has"),
}


@pytest.mark.parametrize("case", sorted(BAD_SOURCES))
def test_converter_bad_source_is_one_line_and_writes_nothing(tmp_path, case):
    edit, needle = BAD_SOURCES[case]
    r, out = _convert(tmp_path, edit)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert "MC_AC25.m" in lines[0] and needle in lines[0], lines[0]
    assert list(out.iterdir()) == []  # nothing written, not even the two good maps


def test_converter_refuses_an_existing_target_without_force(tmp_path):
    r, out = _convert(tmp_path, lambda x: x)
    assert r.returncode == 0 and len(list(out.glob("*.csv"))) == 3
    before = (out / "mc_ac30.csv").read_bytes()
    r2 = subprocess.run([sys.executable, str(CONVERT), "--src-dir", str(tmp_path / "src"), "--out-dir", str(out)],
                        capture_output=True, text=True, cwd=ROOT)
    assert r2.returncode == 2 and "exists; pass --force" in r2.stderr
    assert (out / "mc_ac30.csv").read_bytes() == before


# ---- selecting a map -------------------------------------------------------------------------------------------


def test_selecting_a_map_changes_results(van_params):
    """--set motor.map_file=maps/mc_ac83.csv and the named choice give the same run, which differs from the
    loss-model map's; the motor loss is what moves (the wheel energy is the map's business only through gears)."""
    from twin.backward import run_backward
    from twin.config import apply_overrides
    from twin.cycles import load_cycle
    from twin.studies import maps

    cyc = load_cycle("wltc1")
    base = run_backward(van_params, cyc).summary
    by_set = run_backward(apply_overrides(van_params, ["motor.map_file=maps/mc_ac83.csv"]), cyc).summary
    by_name = run_backward(maps.with_map(van_params, "mc_ac83"), cyc).summary
    assert by_set["energy_battery_net_wh"] == by_name["energy_battery_net_wh"]
    assert by_set["losses_wh"]["motor"] == by_name["losses_wh"]["motor"]
    assert abs(by_set["losses_wh"]["motor"] - base["losses_wh"]["motor"]) > 10.0
    assert by_set["energy_wheel_positive_wh"] == pytest.approx(base["energy_wheel_positive_wh"], rel=1e-12)
    others = {n: run_backward(maps.with_map(van_params, n), cyc).summary["energy_battery_net_wh"]
              for n in ("mc_ac25", "mc_ac30")}
    assert len({*others.values(), by_name["energy_battery_net_wh"], base["energy_battery_net_wh"]}) == 4


def test_parse_maps():
    from twin.studies import maps

    assert maps.parse_maps("all") == ["loss-model", "mc_ac25", "mc_ac30", "mc_ac83"]
    assert maps.parse_maps("mc_ac83, loss-model") == ["mc_ac83", "loss-model"]
    for bad, needle in (("mc_ac99", "unknown map 'mc_ac99'"), ("mc_ac25,mc_ac25", "given twice"), ("", "expects"),
                        ("mc_ac25,", "expects")):
        with pytest.raises(TwinInputError, match=needle):
            maps.parse_maps(bad)


# ---- the band ----------------------------------------------------------------------------------------------------


def test_band_from_numbers():
    """Lowest and highest saving over the measured maps with the map of each end; the loss-model map beside,
    not in the band; the table's cells are those numbers."""
    from twin.studies import maps

    e = {"loss-model": {"nedc": {4.3: 1010.0, 3.54: 1000.0}},
         "mc_a": {"nedc": {4.3: 980.0, 3.54: 1000.0}},
         "mc_b": {"nedc": {4.3: 1030.0, 3.54: 1000.0}},
         "mc_c": {"nedc": {4.3: 1000.0, 3.54: 1000.0}}}
    b = maps.band(e)
    v = b["cycles"]["nedc"]
    assert v["low"] == {"map": "mc_a", "saving_pct": pytest.approx(-2.0)}
    assert v["high"] == {"map": "mc_b", "saving_pct": pytest.approx(3.0)}
    assert v["loss_model_pct"] == pytest.approx(1.0)
    assert b["measured"] == ["mc_a", "mc_b", "mc_c"]
    head, rows = maps.band_rows(b, {"nedc": "NEDC"})
    assert head[:7] == ["cycle", "study (test) [%]", "loss-model [%]", "lowest, measured maps [%]", "map",
                        "highest, measured maps [%]", "map"]
    assert rows == [["NEDC", None, pytest.approx(1.0), pytest.approx(-2.0), "mc_a", pytest.approx(3.0), "mc_b",
                     pytest.approx(-2.0), pytest.approx(3.0), pytest.approx(0.0)]]
    text = maps.format_band(b, {"nedc": "NEDC"})
    assert "-2.00 % (mc_a) to +3.00 % (mc_b) over the 3 measured map(s); +1.00 % with the loss-model map" in text


def test_sweep_over_maps_gives_the_band_of_its_own_points(van_params):
    """run_sweep_maps: the band's ends are the extreme savings computed here from each map's sweep points."""
    from twin.cycles import load_cycle
    from twin.studies import maps, sweep

    by_map = maps.params_per_map(van_params, maps.parse_maps("all"))
    res = sweep.run_sweep_maps(by_map, [load_cycle("nedc"), load_cycle("wltc1")], [4.3, 3.54])
    for c in ("nedc", "wltc1"):
        pct = {}
        for n, r in res["maps"].items():
            e = {p["fr"]: p["energy_battery_terminal_net_wh"] for p in r["cycles"][c]["points"]}
            pct[n] = 100.0 * (e[4.3] - e[3.54]) / e[3.54]
        meas = {n: v for n, v in pct.items() if n != "loss-model"}
        band = res["band"]["cycles"][c]
        assert band["low"]["map"] == min(meas, key=meas.get) and band["low"]["saving_pct"] == min(meas.values())
        assert band["high"]["map"] == max(meas, key=meas.get) and band["high"]["saving_pct"] == max(meas.values())
        assert band["loss_model_pct"] == pct["loss-model"]
    assert res["band"]["cycles"]["nedc"]["study_pct"] == 2.81
    # the maps really differ: the band has width
    nedc = res["band"]["cycles"]["nedc"]
    assert nedc["high"]["saving_pct"] - nedc["low"]["saving_pct"] > 0.5
