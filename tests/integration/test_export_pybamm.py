"""`twin export pybamm` and `twin pybamm`: the profile carries exactly the twin's charge, bad input is one line
with nothing written, and (with the optional extra) PyBaMM runs the WLTC-1 profile within the limits."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from tests.integration.viewruns import make_run
from twin.cli import main
from twin.config import load_vehicle
from twin.export import pybamm as xp
from twin.units import AS_TO_AH

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wltc1(tmp_path_factory) -> Path:  # noqa: ANN001
    return make_run(tmp_path_factory.mktemp("export") / "wltc1", "wltc1")


def _twin_ah(run: Path) -> float:
    """The twin's net charge from its own SOC figures: (SOC start - SOC end) x capacity [Ah]."""
    s = json.loads((run / "summary.json").read_text())
    return (s["soc_start"] - s["soc_end"]) * load_vehicle().battery.max_capacity_ah


@pytest.mark.parametrize("dt", [None, "1", "3"])
def test_the_profile_passes_the_twins_charge(wltc1, tmp_path, dt, capsys):  # noqa: ANN001
    """Integral of current x cells in parallel (linear between the points, as PyBaMM interpolates) = the
    twin's Ah within 1e-6 (relative), at the run's own steps and resampled."""
    out = tmp_path / "p.csv"
    assert main(["export", "pybamm", str(wltc1), "--out", str(out), *(["--dt", dt] if dt else [])]) == 0
    capsys.readouterr()
    t, i, meta = xp.read_profile(out)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert float(meta["duration_s"]) == pytest.approx(t[-1])
    n_p = int(meta["cells_in_parallel"])
    q = float(np.trapezoid(i, t)) * AS_TO_AH * n_p
    assert q == pytest.approx(_twin_ah(wltc1), rel=1e-6)
    assert float(meta["twin_charge_net_ah"]) == pytest.approx(_twin_ah(wltc1), rel=1e-6)
    if dt:
        assert t.size == round(t[-1] / float(dt)) + 2  # one point per bin and the two ends
    for key in ("vehicle", "cycle", "cells_in_series", "initial_soc", "ambient_temperature_c",
                "twin_energy_terminal_wh"):
        assert key in meta
    assert meta["cycle"] == "wltc1"


def test_positive_is_discharge_and_per_cell(wltc1, tmp_path, capsys):  # noqa: ANN001
    import pandas as pd

    out = tmp_path / "p.csv"
    assert main(["export", "pybamm", str(wltc1), "--out", str(out)]) == 0
    capsys.readouterr()
    t, i, meta = xp.read_profile(out)
    ts = pd.read_csv(wltc1 / "timeseries.csv")
    k = 1000  # a step: its point sits at its middle
    mid = ts["time_s"][k] + 0.5 * ts["dt_s"][k]
    j = int(np.argmin(np.abs(t - mid)))
    assert t[j] == pytest.approx(mid)
    assert i[j] == pytest.approx(ts["battery_current_a"][k] / int(meta["cells_in_parallel"]), rel=1e-12)
    assert (ts["battery_current_a"] > 0).any() and ts["battery_internal_power_w"][ts["battery_current_a"] > 0].min() > 0


@pytest.mark.parametrize("args,msg", [
    (["--dt", "0"], "--dt must be > 0"),
    (["--dt", "-1"], "--dt must be > 0"),
    (["--dt", "5000"], "longer than the run"),
    (["--dt", "0.7"], "does not divide"),
])
def test_bad_dt_is_one_line_and_writes_nothing(wltc1, tmp_path, args, msg, capsys):  # noqa: ANN001
    out = tmp_path / "p.csv"
    assert main(["export", "pybamm", str(wltc1), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
    assert list(tmp_path.iterdir()) == []


def test_not_a_run_folder_and_existing_output(wltc1, tmp_path, capsys):  # noqa: ANN001
    out = tmp_path / "p.csv"
    assert main(["export", "pybamm", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["export", "pybamm", str(tmp_path / "empty"), "--out", str(out)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert not out.exists()
    out.write_text("keep")
    assert main(["export", "pybamm", str(wltc1), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_text() == "keep"
    assert main(["export"]) == 2
    capsys.readouterr()


def test_pybamm_runs_wltc1_within_the_limits(wltc1, tmp_path, capsys):  # noqa: ANN001
    """With the extra installed: SPMe on the WLTC-1 profile (1-s bins) completes in under 60 s of CPU time
    (build, discretise, solve; CPU rather than wall time, which a shared machine stretches: 12 s wall when
    idle, 80 s wall with other jobs on its two cores), its voltage stays inside the parameter set's limits,
    and its charge throughput is the twin's within 0.1 %."""
    if xp.pybamm_version() is None:
        pytest.skip("PyBaMM is not installed (the optional extra: pip install -e '.[battery]')")
    out = tmp_path / "cell"
    t0 = time.perf_counter()
    assert main(["pybamm", str(wltc1), "--out", str(out), "--dt", "1", "--json"]) == 0
    wall = time.perf_counter() - t0
    summary = json.loads(capsys.readouterr().out)
    f = summary["pybamm"]
    assert f["model"] == "SPMe" and f["parameter_set"] == "Chen2020"
    assert f["pybamm_cpu_s"] < 60.0, f"PyBaMM took {f['pybamm_cpu_s']:.1f} s CPU ({f['pybamm_time_s']:.1f} s wall)"
    lo, hi = f["cell_voltage_v"]["limits"]
    assert lo <= f["cell_voltage_v"]["min"] <= f["cell_voltage_v"]["max"] <= hi
    q = f["charge_pack_ah"]
    assert q["twin"] == pytest.approx(_twin_ah(wltc1), rel=1e-6)
    assert abs(q["rel_difference"]) < 1e-3
    assert np.isfinite(f["energy_pack_terminal_wh"]["rel_difference"])  # reported, whatever its size
    for name in xp_files():
        assert (out / name).is_file(), name
    import pandas as pd

    cell = pd.read_csv(out / "cell.csv")
    assert {"voltage_pybamm_v", "voltage_twin_v", "soc_pybamm", "soc_twin", "heat_pybamm_w", "heat_twin_w"} <= set(cell)
    print(f"\nPyBaMM {f['pybamm_version']} SPMe WLTC-1: {f['pybamm_time_s']:.1f} s wall, {f['pybamm_cpu_s']:.1f} s CPU "
          f"(command {wall:.1f} s); charge "
          f"{100 * q['rel_difference']:+.5f} %, energy {100 * f['energy_pack_terminal_wh']['rel_difference']:+.2f} %")


def xp_files() -> tuple[str, ...]:
    from twin.cli.export import CELL_FILES

    return CELL_FILES


def test_pybamm_refuses_without_the_extra_or_with_a_bad_model(wltc1, tmp_path, capsys, monkeypatch):  # noqa: ANN001
    assert main(["pybamm", str(wltc1), "--out", str(tmp_path / "c"), "--model", "p2d"]) == 2
    assert "SPMe, DFN" in capsys.readouterr().err
    monkeypatch.setattr(xp, "pybamm_version", lambda: None)
    assert main(["pybamm", str(wltc1), "--out", str(tmp_path / "c")]) == 2
    assert "pip install -e '.[battery]'" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
