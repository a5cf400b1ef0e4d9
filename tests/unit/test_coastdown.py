"""Coast-down fitting: F0, F1, F2 recovered from simulated coast-downs with sensor noise, within GTR 15's
10 N at every reference speed; the equivalent mass in neutral is the MuJoCo dyno's; bad runs exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp

from twin.cli import main
from twin.lab.coastdown import TOLERANCE_N, fit_coastdown
from twin.physics.vehicle import neutral_equivalent_mass_kg
from twin.config import load_vehicle
from twin.physics.road_load import road_load_coefficients

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "models" / "van" / "examples" / "coastdown_dyno.csv"


def analytic_coast(f0, f1, f2, m_kg, v0_kph=130.0, v1_kph=10.0, rate_hz=10.0):
    """m dv/dt = -(f0 + f1 v + f2 v^2), integrated to 1e-11 (an independent reference)."""
    def stop(t, y):
        return y[0] - v1_kph / 3.6
    stop.terminal = True
    sol = solve_ivp(lambda t, y: [-(f0 + f1 * y[0] + f2 * y[0] ** 2) / m_kg], (0.0, 600.0), [v0_kph / 3.6],
                    events=stop, rtol=1e-11, atol=1e-12, dense_output=True)
    t = np.arange(0.0, sol.t_events[0][0], 1.0 / rate_hz)
    return t, sol.sol(t)[0]


def _force_errors(fit, f0, f1, f2):
    v = np.array([b["speed_kmh"] for b in fit["bands"]]) / 3.6
    c = fit["coefficients"]
    return c["f0_n"] + c["f1_n_per_mps"] * v + c["f2_n_per_mps2"] * v ** 2 - (f0 + f1 * v + f2 * v ** 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_three_terms_from_a_noisy_analytic_coast(seed):
    f0, f1, f2, m = 180.0, 2.5, 0.55, 1425.0
    t, v = analytic_coast(f0, f1, f2, m)
    v_noisy = v + np.random.default_rng(seed).normal(0.0, 0.05 / 3.6, v.size)  # 0.05 km/h sensor noise
    fit = fit_coastdown([(t, v_noisy, "analytic")], m)
    assert [b["speed_kmh"] for b in fit["bands"]] == [20, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120]
    assert np.max(np.abs(_force_errors(fit, f0, f1, f2))) < 0.3 * TOLERANCE_N  # 3 N, GTR 15 allows 10 N
    c, se = fit["coefficients"], fit["standard_error"]
    assert c["f0_n"] == pytest.approx(f0, rel=0.02)
    assert c["f2_n_per_mps2"] == pytest.approx(f2, rel=0.02)
    for k, truth in (("f0_n", f0), ("f1_n_per_mps", f1), ("f2_n_per_mps2", f2)):
        assert abs(c[k] - truth) < 4 * se[k] + 1e-9, k  # the band method's own bias is below the noise
    assert fit["correlation"]["f0_n"]["f1_n_per_mps"] < -0.8  # f0 and f1 trade off, as expected


def test_several_runs_use_the_harmonic_mean_and_report_accuracy():
    f0, f1, f2, m = 180.0, 2.5, 0.55, 1425.0
    t, v = analytic_coast(f0, f1, f2, m)
    rng = np.random.default_rng(9)
    runs = [(t, v + rng.normal(0.0, 0.05 / 3.6, v.size), f"run{i}") for i in range(4)]
    fit = fit_coastdown(runs, m)
    assert fit["n_runs"] == 4
    assert all(0 < b["statistical_accuracy_pct"] < 3.0 for b in fit["bands"])  # GTR 15: p <= 3 %
    assert np.max(np.abs(_force_errors(fit, f0, f1, f2))) < 0.3 * TOLERANCE_N


def test_mujoco_dyno_coastdown_recovers_the_van_road_load(van_params):
    from twin.forward import coastdown

    cd = coastdown(van_params, ROOT / "scenes" / "dyno.xml", v0_kph=125.0, v1_kph=12.0)
    m_eq = neutral_equivalent_mass_kg(van_params)
    assert m_eq == pytest.approx(cd["m_eq_neutral_kg"], rel=1e-12)
    rl = road_load_coefficients(van_params)
    t = np.arange(0.0, cd["time_s"][-1], 0.1)
    v = np.interp(t, cd["time_s"], cd["speed_mps"]) + np.random.default_rng(4).normal(0.0, 0.05 / 3.6, t.size)
    fit = fit_coastdown([(t, v, "dyno")], m_eq)
    err = _force_errors(fit, rl.f0_n, rl.f1_n_per_mps, rl.f2_n_per_mps2)
    assert np.max(np.abs(err)) < TOLERANCE_N
    assert fit["coefficients"]["f0_n"] == pytest.approx(rl.f0_n, rel=0.02)
    assert fit["coefficients"]["f2_n_per_mps2"] == pytest.approx(rl.f2_n_per_mps2, rel=0.03)


def test_cli_writes_a_loadable_road_load_block(tmp_path, capsys, van_params):
    out = tmp_path / "rl.yaml"
    assert main(["coastdown", str(EXAMPLE), "--out", str(out)]) == 0
    text, _ = capsys.readouterr()
    assert "f0_n:" in text and "95 % interval" in text
    block = yaml.safe_load(out.read_text())["road_load"]
    assert set(block) == {"f0_n", "f1_n_per_mps", "f2_n_per_mps2"}
    p = load_vehicle(ROOT / "models" / "van" / "params.yaml", [f"road_load.{k}={v}" for k, v in block.items()])
    truth = road_load_coefficients(van_params)
    for v in (20.0 / 3.6, 60.0 / 3.6, 110.0 / 3.6):
        assert abs(float(road_load_coefficients(p).f0_n + road_load_coefficients(p).f1_n_per_mps * v
                         + road_load_coefficients(p).f2_n_per_mps2 * v * v)
                   - float(truth.f0_n + truth.f2_n_per_mps2 * v * v)) < TOLERANCE_N
    assert main(["coastdown", str(EXAMPLE), "--out", str(out)]) == 2  # exists: refused without --force
    assert "exists" in capsys.readouterr()[1]


def _write(path, t, v_kmh):
    path.write_text("time_s,speed_kmh\n" + "\n".join(f"{a:.3f},{b:.4f}" for a, b in zip(t, v_kmh)) + "\n")
    return path


@pytest.mark.parametrize("case,needle", [
    ("rises", "speed rises by"),
    ("short", "4 are needed"),
    ("band", "--band must be > 0"),
])
def test_bad_coastdown_one_line_exit_2(case, needle, tmp_path, capsys):
    t, v = analytic_coast(180.0, 2.5, 0.55, 1425.0)
    v_kmh = v * 3.6
    if case == "rises":
        v_kmh = v_kmh + np.where((t > 40) & (t < 45), 5.0, 0.0)  # the driver touched the pedal
    if case == "short":
        keep = v_kmh > 85.0  # three bands left: 100, 110, 120 km/h
        t, v_kmh = t[keep], v_kmh[keep]
    path = _write(tmp_path / "cd.csv", t, v_kmh)
    out = tmp_path / "rl.yaml"
    argv = ["coastdown", str(path), "--out", str(out)] + (["--band", "0"] if case == "band" else [])
    code = main(argv)
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert not out.exists()
