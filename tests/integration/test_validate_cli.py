"""`twin validate` against runs the twin made itself: zero error up to the injected noise, and a clear
error when a parameter is wrong."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from twin.cli import main
from twin.config import load_vehicle
from twin.cycles import Cycle, load_cycle

ROOT = Path(__file__).resolve().parents[2]
SCENE = str(ROOT / "scenes" / "dyno.xml")
CURRENT_NOISE_A = 0.5


def _validate(capsys, *argv):
    code = main(["validate", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)["runs"][0]


@pytest.fixture(scope="module")
def backward_run(tmp_path_factory):
    """300 s of the NEDC through the backward model (schedule gears), logged at its own 1-s step: the
    speed exactly, the other channels as the model's interval values, the current with 0.5 A noise."""
    from twin.backward import run_backward

    p = load_vehicle(ROOT / "models" / "van" / "params.yaml")
    nedc = load_cycle("nedc")
    cyc = Cycle("part", nedc.time_s[:301], nedc.speed_mps[:301])
    res = run_backward(p, cyc, "schedule", repair=False)
    s = res.series
    k = np.r_[np.arange(300), 299]  # sample i holds interval i; the last sample, the last interval
    rng = np.random.default_rng(3)
    df = pd.DataFrame({
        "time_s": cyc.time_s, "speed_mps": cyc.speed_mps,
        "battery_voltage_v": s["battery_voltage_v"][k],
        "battery_current_a": s["battery_current_a"][k] + rng.normal(0.0, CURRENT_NOISE_A, 301),
        "wheel_power_w": s["wheel_power_w"][k], "gear": s["gear"][k].astype(int)})
    path = tmp_path_factory.mktemp("bwd") / "bwd_run.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    return path, df, s


def test_backward_on_its_own_run_is_exact_up_to_the_noise(backward_run, capsys):
    path, df, s = backward_run
    f = _validate(capsys, str(path), "--model", "backward", "--smooth", "0")
    cur = f["samples"]["battery_current_a"]
    # the current's residual is the injected noise: RMSE = 0.5 A within its sampling spread (n = 301)
    assert cur["rmse"] == pytest.approx(CURRENT_NOISE_A, rel=0.15)
    assert abs(cur["bias"]) < 4 * CURRENT_NOISE_A / np.sqrt(301)
    # wheel power carries no noise: the wheel energies agree to rounding
    for key in ("wheel_positive_wh", "wheel_negative_wh"):
        assert f["energy"][key]["diff"] == pytest.approx(0.0, abs=1e-6)
    # battery energy: the noise integrated (sigma_E = V sigma_I sqrt(n) 1 s = 0.32 Wh here)
    sigma_e_wh = float(np.mean(df["battery_voltage_v"])) * CURRENT_NOISE_A * np.sqrt(301) / 3600.0
    assert abs(f["energy"]["battery_net_wh"]["diff"]) < 4 * sigma_e_wh
    assert f["samples"]["wheel_force_n"]["rmse"] < 1e-6


def test_backward_with_a_wrong_mass_is_clearly_off(backward_run, capsys):
    path, _, _ = backward_run
    f = _validate(capsys, str(path), "--model", "backward", "--smooth", "0", "--set", "vehicle.mass_kg=1500")
    assert f["energy"]["battery_net_wh"]["diff_pct"] > 3.0  # heavier van, more energy
    assert f["samples"]["battery_current_a"]["rmse"] > 5 * CURRENT_NOISE_A
    assert f["samples"]["wheel_force_n"]["rmse"] > 30.0


@pytest.fixture(scope="module")
def forward_run(tmp_path_factory):
    """200 s of the NEDC (R83 gears) through the forward model, logged at 10 Hz with the default sensor
    noise (speed 0.05 km/h, voltage 0.2 V, current 0.5 A, wheel power 50 W) and a 0.3-s current dropout."""
    from twin.forward import run_forward
    from twin.lab.synthetic import measured_frame, write_measured_csv

    p = load_vehicle(ROOT / "models" / "van" / "params.yaml")
    nedc = load_cycle("nedc")
    cyc = Cycle("part", nedc.time_s[:201], nedc.speed_mps[:201], gears=nedc.gears, phase=nedc.phase[:201])
    res = run_forward(p, cyc, SCENE, record_trajectory=False)
    df = measured_frame(res, rate_hz=10.0, seed=5, dropout=("battery_current_a", 100.0, 0.3))
    path = tmp_path_factory.mktemp("fwd") / "fwd_run.csv"
    write_measured_csv(df, path)
    return path


def test_forward_on_its_own_run_agrees_up_to_noise(forward_run, capsys, tmp_path):
    out = tmp_path / "val"
    code = main(["validate", str(forward_run), "--model", "forward", "--scene", SCENE, "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    assert "battery net [Wh]" in text and "dropouts in battery_current_a: 0.30 s" in text
    f = json.loads((out / "validation.json").read_text())["runs"][0]
    assert {p.name for p in out.iterdir()} == {"validation.json", "fwd_run_overlay.png", "fwd_run_residuals.png"}
    e = f["energy"]
    # the model drives the logged speed with its own PI driver: what is left is the sensor noise and
    # the driver's small deviation from the logged speed (measured 0.1-0.2 % on the net energy)
    assert abs(e["battery_net_wh"]["diff_pct"]) < 0.5
    assert abs(e["battery_discharge_wh"]["diff_pct"]) < 1.0
    assert abs(e["wheel_positive_wh"]["diff_pct"]) < 1.0
    assert f["samples"]["battery_power_w"]["r2"] > 0.97
    assert abs(f["samples"]["battery_current_a"]["bias"]) < 0.3
    assert f["model_speed_rmse_kmh"] < 0.2
    # and with a 10 % heavier van the same run is clearly off
    f2 = _validate(capsys, str(forward_run), "--model", "forward", "--scene", SCENE, "--set", "vehicle.mass_kg=1507")
    assert f2["energy"]["battery_net_wh"]["diff_pct"] > 3.0
    assert f2["samples"]["battery_power_w"]["r2"] < f["samples"]["battery_power_w"]["r2"]


def test_existing_out_is_refused_without_force(backward_run, tmp_path, capsys):
    path, _, _ = backward_run
    out = tmp_path / "val"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    code = main(["validate", str(path), "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 2 and "exists (pass --force" in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    # the one output rule (twin.io.claim_output): --force replaces earlier results whole, never a foreign folder
    assert main(["validate", str(path), "--out", str(out), "--force"]) == 2
    assert "holds no results of the twin" in capsys.readouterr()[1]
    (out / "validation.json").write_text("{}")
    assert main(["validate", str(path), "--out", str(out), "--force"]) == 0
    capsys.readouterr()
    assert (out / "validation.json").read_text() != "{}" and not (out / "keep.txt").exists()


def test_example_file_validates_per_phase(capsys):
    f = _validate(capsys, str(ROOT / "models" / "van" / "examples" / "measured_nedc.csv"))
    assert [p["phase"] for p in f["phases"]] == ["ECE", "EUDC"]
    whole = f["energy"]["battery_net_wh"]
    parts = sum(p["energy"]["battery_net_wh"]["test"] for p in f["phases"])
    assert parts == pytest.approx(whole["test"], rel=1e-3)  # the phases tile the run (one shared sample)
    assert f["gears"].startswith("logged")
    assert f["dropouts"]["battery_current_a"]["seconds"] == pytest.approx(1.0)
