"""`twin cycles --vehicle`, `--show NAME --csv`, `--cycle wltc` and `--downscale/--cap` end to end; bad
adaptations are one line on stderr and exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twin.lab import wltc
from twin.cli import main
from twin.config import load_vehicle
from twin.cycles import load_cycle

ROOT = Path(__file__).resolve().parents[2]
SCENE = str(ROOT / "scenes" / "dyno.xml")


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cycles_vehicle_names_the_paragraphs(capsys):
    code, out, _ = run_cli(capsys, "cycles", "--vehicle")
    assert code == 0
    for text in ("20.02 W/kg", "class 1 by PMR", "§2.1-2.3", "v_max 111.7 km/h", "class assigned: 3a", "§2.3.2",
                 "§8.2.3, §8.3", "0.521", "0.363", "wltc3a-dsc0.521", "§9"):
        assert text in out
    code, out, _ = run_cli(capsys, "cycles", "--vehicle", "--json")
    rep = json.loads(out)
    assert [r["f_dsc"] for r in rep["downscaling"]] == [0.0, 0.363, 0.521]
    assert rep["class_by_pmr"] == 1 and rep["class_assigned"] == "3a"


def test_show_csv_reads_back(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "cycles", "--show", "wltc3b", "--downscale", "0.3", "--cap", "90", "--csv")
    assert code == 0
    path = tmp_path / "trace.csv"
    path.write_text(out, encoding="utf-8")
    back = load_cycle(str(path))
    ref = wltc.adapt_cycle("wltc3b", downscale=0.3, cap=90.0).cycle
    np.testing.assert_allclose(back.speed_kph, ref.speed_kph, atol=1e-4)
    assert back.max_speed_mps * 3.6 == pytest.approx(90.0)


def test_run_backward_on_the_assigned_cycle(capsys):
    code, out, _ = run_cli(capsys, "run", SCENE, "--cycle", "wltc", "--model", "backward", "--json")
    assert code == 0
    s = json.loads(out)
    assigned = wltc.assigned_cycle(load_vehicle()).cycle
    assert s["cycle"] == assigned.name == "wltc3a-dsc0.521"
    assert s["distance_ref_km"] == pytest.approx(assigned.distance_m / 1000.0)


@pytest.mark.parametrize(("argv", "msg"), [
    (["cycles", "--show", "wltc3b", "--downscale", "1"], "[0, 1)"),
    (["cycles", "--show", "wltc3b", "--downscale", "-0.2"], "[0, 1)"),
    (["cycles", "--show", "wltc3b", "--cap", "-3"], "> 0 km/h"),
    (["cycles", "--show", "wltc3b", "--cap", "140"], "131.3 km/h"),
    (["cycles", "--show", "nedc", "--downscale", "0.1"], "WLTC only"),
    (["run", SCENE, "--cycle", "nedc", "--cap", "80", "--model", "backward"], "WLTC only"),
    (["run", SCENE, "--cycle", "wltc", "--cap", "80", "--model", "backward"], "already adapted"),
    (["sweep", "--fr", "4.3", "--cycle", "nedc", "--downscale", "auto"], "WLTC only"),
    (["cycles", "--csv"], "need --show"),
])
def test_bad_adaptation_is_one_line_exit_2(capsys, argv, msg):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and msg in err


def test_the_summary_names_exactly_which_trace_was_driven():
    """Issue 13: a run on the assigned WLTC says in its summary which trace it drove (class, f_dsc, v_cap,
    distance, duration), for both models."""
    import twin
    from twin.lab import wltc

    p = twin.load_vehicle()
    adapted = wltc.assigned_cycle(p)
    s = twin.run_backward(p, adapted.cycle).summary
    assert s["cycle"] == adapted.cycle.name and s["cycle_source"] == adapted.cycle.source
    for part in (f"class {adapted.base[4:]}", f"f_dsc {adapted.f_dsc:.3f}", "v_cap", "1800 s",
                 f"{adapted.cycle.distance_m / 1000:.3f} km"):
        assert part in s["cycle_source"], part
    assert s["duration_s"] == adapted.cycle.duration_s
