"""`twin calibrate`: truth recovery from runs the twin made under hidden parameters, with DAQ effects; an
unidentifiable pair is named; bad keys and bounds are one line, exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from twin.cli import main
from twin.config import apply_overrides, load_vehicle
from twin.cycles import Cycle, load_cycle

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "models" / "van" / "params.yaml"
#: hidden truth: five keys moved by 3-20 % from the shipped van
TRUTH = {"road_load.f0_n": 201.5955 * 1.15, "road_load.f2_n_per_mps2": 0.5741575 * 0.88, "vehicle.mass_kg": 1370 * 1.06,
         "battery.internal_resistance_ohm": 0.07 * 1.2, "driveline.gearbox_efficiency": 0.95 * 0.97}


def make_hidden_runs(d: Path, offset_a: float) -> list[str]:
    """NEDC at 4.3 and WLTC-2 at 3.54 through the backward model under TRUTH, logged at 10 Hz with
    noise (0.2 V, 0.5 A, 50 W), a current offset and a 0.5-s current dropout; sidecars give the ratio."""
    from twin.backward import run_backward

    hidden = apply_overrides(load_vehicle(PARAMS), [f"{k}={v!r}" for k, v in TRUTH.items()])
    paths = []
    for i, (name, fr) in enumerate((("nedc", 4.3), ("wltc2", 3.54))):
        cyc = load_cycle(name)
        res = run_backward(hidden.with_final_ratio(fr), Cycle(name, cyc.time_s, cyc.speed_mps), "schedule",
                           repair=False)
        s = res.series
        t = np.arange(0.0, cyc.time_s[-1] + 1e-9, 0.1)
        k = np.clip(np.searchsorted(s["time_s"], t + 1e-9, side="right") - 1, 0, len(s["time_s"]) - 1)
        rng = np.random.default_rng(10 + i)
        df = pd.DataFrame({
            "time_s": t, "speed_mps": np.interp(t, cyc.time_s, cyc.speed_mps),
            "battery_voltage_v": s["battery_voltage_v"][k] + rng.normal(0, 0.2, t.size),
            "battery_current_a": s["battery_current_a"][k] + rng.normal(0, 0.5, t.size) + offset_a,
            "wheel_power_w": s["wheel_power_w"][k] + rng.normal(0, 50.0, t.size),
            "gear": s["gear"][k].astype(int)})
        df.loc[(t >= 300.0) & (t < 300.5), "battery_current_a"] = np.nan
        path = d / f"{name}_run.csv"
        df.to_csv(path, index=False, float_format="%.10g")
        (d / f"{name}_run.yaml").write_text(f"final_ratio: {fr}\n")
        paths.append(str(path))
    return paths


@pytest.fixture(scope="module")
def hidden_runs(tmp_path_factory):
    return make_hidden_runs(tmp_path_factory.mktemp("cal"), offset_a=0.1)


def _fit(capsys, runs, *extra):
    code = main(["calibrate", *runs, "--fit", ",".join(TRUTH), "--smooth", "0", "--json", *extra])
    text, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(text)


def test_truth_recovery_within_three_standard_errors_without_offset(tmp_path, capsys):
    fit = _fit(capsys, make_hidden_runs(tmp_path, offset_a=0.0))
    for k, truth in TRUTH.items():
        got, se = fit["fitted"][k], fit["standard_error"][k]
        assert got == pytest.approx(truth, rel=0.02), k
        assert abs(got - truth) < 3 * se, k  # noise only: the standard errors are honest


def test_truth_recovery_five_keys_with_offset(hidden_runs, capsys, tmp_path):
    out = tmp_path / "fitted.yaml"
    fit = _fit(capsys, hidden_runs, "--out", str(out))
    for k, truth in TRUTH.items():
        # the 2 %; the 0.1 A offset is a systematic error the standard errors do not cover
        assert fit["fitted"][k] == pytest.approx(truth, rel=0.02), k
    assert not fit["unidentifiable_pairs"]
    # the fitted file is complete and loadable, and says where it came from
    p = load_vehicle(out)
    assert p.vehicle.mass_kg == pytest.approx(fit["fitted"]["vehicle.mass_kg"])
    assert "fitted by `twin calibrate`" in out.read_text().splitlines()[0]
    before_after = fit["before_after"][0]["battery_net_wh_diff_pct"]
    assert abs(before_after[1]) < 0.2 < abs(before_after[0])


def test_plots_show_the_fit(hidden_runs, capsys, tmp_path):
    """--plots: one before/after figure per run, the correlation matrix and calibration.json (the fit's
    figures, the same as --json prints); an existing folder is refused without --force."""
    plots = tmp_path / "plots"
    fit = _fit(capsys, hidden_runs[:1], "--plots", str(plots))
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["calibration.json", "correlation.png", "nedc_run_before_after.png"]
    saved = json.loads((plots / "calibration.json").read_text())
    assert saved["fitted"] == fit["fitted"] and saved["keys"] == list(TRUTH)
    assert all((plots / n).stat().st_size > 10_000 for n in names if n.endswith(".png"))
    code = main(["calibrate", hidden_runs[0], "--fit", "road_load.f0_n", "--plots", str(plots)])
    _, err = capsys.readouterr()
    assert code == 2 and "--plots" in err and "--force" in err
    assert sorted(p.name for p in plots.iterdir()) == names  # untouched


def test_an_interrupt_while_the_plots_are_drawn_leaves_neither_output(hidden_runs, capsys, tmp_path, monkeypatch):
    """Ctrl-C (or SIGTERM, which unwinds the same way) while --plots is drawn: exit 130 and neither the fit file
    nor the plots folder exists; the fit file used to be in place already (issue 23)."""
    from twin.lab import calibration

    def interrupted(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise KeyboardInterrupt

    monkeypatch.setattr(calibration, "before_after_figure", interrupted)
    out, plots = tmp_path / "fitted.yaml", tmp_path / "plots"
    code = main(["calibrate", hidden_runs[0], "--fit", "road_load.f0_n", "--out", str(out), "--plots", str(plots)])
    _, err = capsys.readouterr()
    assert code == 130, err
    assert not out.exists() and not plots.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".twin-")]


def test_unidentifiable_pair_is_named(hidden_runs, capsys):
    code = main(["calibrate", hidden_runs[0], "--fit", "driveline.gearbox_efficiency,driveline.final_drive_efficiency",
                 "--smooth", "0"])
    text, err = capsys.readouterr()
    assert code == 0, err
    assert ("driveline.gearbox_efficiency and driveline.final_drive_efficiency cannot be told apart" in text)


@pytest.mark.parametrize("argv,needle", [
    (["--fit", "vehicle.mass_kgg"], "unknown parameter key 'vehicle.mass_kgg'"),
    (["--fit", "motor.map_file"], "is not a number"),
    (["--fit", "vehicle.mass_kg", "--bounds", "vehicle.mass_kg=1500:1200"], "needs LO < HI"),
    (["--fit", "vehicle.mass_kg", "--bounds", "vehicle.mass_kg=1500"], "expects KEY=LO:HI"),
    (["--fit", "vehicle.mass_kg", "--bounds", "road_load.f0_n=1:2"], "is not one of the fitted keys"),
    (["--fit", "vehicle.mass_kg,vehicle.mass_kg"], "named twice"),
])
def test_bad_fit_arguments(argv, needle, hidden_runs, tmp_path, capsys):
    out = tmp_path / "fitted.yaml"
    code = main(["calibrate", hidden_runs[0], *argv, "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert not out.exists()



SCENE = str(ROOT / "scenes" / "dyno.xml")
CHECK_KEYS = "road_load.f0_n,vehicle.mass_kg,battery.internal_resistance_ohm,driveline.gearbox_efficiency"


@pytest.fixture(scope="module")
def forward_hidden_run(tmp_path_factory):
    """The first 400 s of the NEDC (R83 gears) through the forward model under TRUTH, logged at 10 Hz with
    the default DAQ noise: data the backward model does not reproduce exactly (the forward driver's
    transients), as a real run."""
    from twin.forward import run_forward
    from twin.lab.synthetic import measured_frame, write_measured_csv

    hidden = apply_overrides(load_vehicle(PARAMS), [f"{k}={v!r}" for k, v in TRUTH.items()])
    nedc = load_cycle("nedc")
    cyc = Cycle("part", nedc.time_s[:401], nedc.speed_mps[:401], gears=nedc.gears, phase=nedc.phase[:401])
    path = tmp_path_factory.mktemp("fwdcal") / "fwd_run.csv"
    write_measured_csv(measured_frame(run_forward(hidden, cyc, SCENE, record_trajectory=False), seed=7), path)
    return str(path)


def test_check_forward_revalidates_start_and_fit(forward_hidden_run, capsys, tmp_path):
    """--check forward: the forward figures are those of `twin validate --model forward` on the start and
    the fitted set; the verdict follows the stated tolerance."""
    from twin.lab.calibration import FORWARD_CHECK_TOLERANCE_PCT

    out = tmp_path / "fitted.yaml"
    code = main(["calibrate", forward_hidden_run, "--fit", CHECK_KEYS, "--check", "forward", "--scene", SCENE,
                 "--json", "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    fit = json.loads(text)
    check = fit["forward_check"]
    row = check["runs"][0]
    net = row["figures"]["battery_net_wh_diff_pct"]
    # the backward columns are the before/after table's
    assert net["backward"] == fit["before_after"][0]["battery_net_wh_diff_pct"]
    # the forward columns: `twin validate --model forward` with the start and with the fitted file
    runs = []
    for extra in ([], ["--params", str(out)]):
        assert main(["validate", forward_hidden_run, "--model", "forward", "--scene", SCENE, "--json", *extra]) == 0
        runs.append(json.loads(capsys.readouterr()[0])["runs"][0])
    for j, f in enumerate(runs):
        assert net["forward"][j] == pytest.approx(f["energy"]["battery_net_wh"]["diff_pct"], rel=1e-9, abs=1e-9)
        assert row["figures"]["battery_current_a_rmse"]["forward"][j] == pytest.approx(
            f["samples"]["battery_current_a"]["rmse"], rel=1e-9)
    # the hidden van is 15 % more road load, 6 % heavier, ...: the forward model with the start set misses
    # the energy by far more than the tolerance; with the fitted set by less than half of it
    assert abs(net["forward"][0]) > 3 * FORWARD_CHECK_TOLERANCE_PCT
    assert abs(net["forward"][1]) < 0.5 * FORWARD_CHECK_TOLERANCE_PCT
    assert check["confirmed"] is (abs(net["forward"][1]) <= FORWARD_CHECK_TOLERANCE_PCT) is True
    assert "forward check: confirmed" in out.read_text()


def test_check_forward_refuses_a_fit_it_contradicts(forward_hidden_run, capsys, tmp_path):
    """A fit held far from the truth by its bounds: the forward model misses the energy, says so, and the
    result is refused (exit 3, as a dyno setting that does not converge): nothing is written."""
    out = tmp_path / "fitted.yaml"
    code = main(["calibrate", forward_hidden_run, "--fit", "vehicle.mass_kg", "--bounds", "vehicle.mass_kg=1900:2000",
                 "--check", "forward", "--scene", SCENE, "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 3, err
    assert "the forward model contradicts the fit on fwd_run" in text
    assert "confirms" not in text
    assert err.startswith("twin: result refused: ") and err.count("\n") == 1 and "nothing written" in err
    assert not out.exists()
