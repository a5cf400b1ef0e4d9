"""`twin calibrate --targets`: a bad targets file is one line, exit 2, nothing written; truth recovery from
scalar targets the twin made under hidden parameters; the shipped study fit loads, says where it came from
and differs from the Table 1 van only in what it was fitted in; the report's study-fit section."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from twin.cli import main
from twin.config import apply_overrides, load_vehicle

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "models" / "van" / "params.yaml"
STUDY_FIT = ROOT / "models" / "van" / "study_fit.yaml"
STUDY_TARGETS = ROOT / "models" / "van" / "study_targets.yaml"
#: hidden truth: the dyno's road load and the gearbox efficiency moved by 3-15 %
TRUTH = {"road_load.f0_n": 201.5955 * 1.15, "road_load.f2_n_per_mps2": 0.5741575 * 0.88,
         "driveline.gearbox_efficiency": 0.95 * 0.97}


def _write(path: Path, targets: list[dict], **top) -> Path:  # noqa: ANN003
    path.write_text(yaml.safe_dump({**top, "targets": targets}, sort_keys=False))
    return path


@pytest.mark.parametrize("target,needle", [
    ({"kind": "range_km", "cycle": "nedc", "fr": 4.3, "value": 100.0, "sigma": 1.0}, "unknown kind 'range_km'"),
    ({"kind": "cycle_energy_wh", "cycle": "nedc", "value": 900.0, "sigma": 1.0}, "missing field 'fr'"),
    ({"kind": "cycle_energy_wh", "cycle": "nedc", "fr": 4.3, "value": "a lot", "sigma": 1.0}, "must be a number"),
    ({"kind": "cycle_energy_wh", "cycle": "nedc", "fr": 4.3, "value": 900.0, "sigma": 0}, "sigma must be > 0"),
])
def test_a_bad_targets_file_is_one_line_exit_2_nothing_written(target, needle, tmp_path, capsys) -> None:  # noqa: ANN001
    path = _write(tmp_path / "t.yaml", [target])
    out = tmp_path / "fit.yaml"
    code = main(["calibrate", "--targets", str(path), "--fit", "road_load.f0_n", "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["t.yaml"]


def test_nothing_to_fit_and_loss_keys_without_the_loss_model_are_refused(tmp_path, capsys) -> None:  # noqa: ANN001
    assert main(["calibrate", "--fit", "road_load.f0_n"]) == 2
    assert "give MEASURED runs, --targets FILE, or both" in capsys.readouterr().err
    path = _write(tmp_path / "t.yaml", [{"kind": "top_speed_kmh", "fr": 4.3, "gear": 5, "value": 110, "sigma": 1}])
    assert main(["calibrate", "--targets", str(path), "--fit", "motor.loss_model.windage_w_s2_per_rad2"]) == 2
    assert "add --set motor.loss_source=model" in capsys.readouterr().err
    assert main(["calibrate", "--targets", str(path), "--out", str(tmp_path / "x.yaml")]) == 2
    assert "--fit KEY" in capsys.readouterr().err and not (tmp_path / "x.yaml").exists()


def test_truth_recovery_from_scalar_targets(tmp_path, capsys) -> None:  # noqa: ANN001
    """Targets computed here under TRUTH (backward runs, the steady study, the top-speed search); the fit from
    the shipped van recovers every key within 2 %."""
    from twin.backward import run_backward
    from twin.cycles import load_cycle
    from twin.powertrain import top_speed_mps
    from twin.runs import steady_point
    from twin.units import MPS_TO_KPH

    hidden = apply_overrides(load_vehicle(PARAMS), [f"{k}={v!r}" for k, v in TRUTH.items()])
    targets = []
    for cycle, fr in (("nedc", 4.3), ("wltc2", 3.54)):
        e = run_backward(hidden.with_final_ratio(fr), load_cycle(cycle), None).summary["energy_battery_terminal_net_wh"]
        targets.append({"kind": "cycle_energy_wh", "cycle": cycle, "fr": fr, "value": float(e), "sigma": 0.5})
    for v, fr in ((50.0, 4.3), (100.0, 3.54)):
        eff = steady_point("backward", hidden.with_final_ratio(fr), v, 5)["efficiency"]
        targets.append({"kind": "efficiency_pct", "speed_kmh": v, "gear": 5, "fr": fr, "value": 100.0 * eff,
                        "sigma": 0.05})
    i5 = hidden.driveline.gear_ratios[-1] * 4.3
    v_top = top_speed_mps(hidden, i5, loaded=True, refine=True) * MPS_TO_KPH
    targets.append({"kind": "top_speed_kmh", "fr": 4.3, "gear": 5, "value": v_top, "sigma": 0.05})
    path = _write(tmp_path / "hidden.yaml", targets)
    out = tmp_path / "fit.yaml"
    code = main(["calibrate", "--targets", str(path), "--fit", ",".join(TRUTH), "--loss", "linear", "--json",
                 "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    fit = json.loads(text)
    for k, truth in TRUTH.items():
        assert fit["fitted"][k] == pytest.approx(truth, rel=0.02), k
    assert all(abs(r["residual_sigma"]) < 1.0 and r["met"] == "1 sigma" for r in fit["targets"])
    assert max(abs(r["residual_sigma"]) for r in fit["targets"]) < 1.0 < max(
        abs(r["model_before"] - r["lo"]) / r["sigma"] for r in fit["targets"])
    # the fitted file loads, names its files relative to where it lies, and says how it was made
    p = load_vehicle(out)
    assert p.motor_map_path.is_file() and p.study_figures_path.is_file()
    head = out.read_text().splitlines()[:2]
    assert f"to: targets {path}" in head[0] and head[1].startswith("#   command: twin calibrate --targets")


def _header_keys(text: str) -> set[str]:
    """The fitted keys a fitted file's header lists ('#   KEY: start -> fitted ...')."""
    return {line[4:].split(":")[0] for line in text.splitlines() if line.startswith("#   ") and " -> " in line}


def test_the_study_fit_loads_says_where_it_came_from_and_keeps_the_table_1_van_elsewhere(van_params) -> None:  # noqa: ANN001
    from twin.lab import targets as tg
    from twin.studies.report import changed_keys, fitted_by

    fit = load_vehicle(STUDY_FIT)
    text = STUDY_FIT.read_text()
    assert text.startswith("# fitted by `twin calibrate`") and "to: targets models/van/study_targets.yaml" in text
    command = fitted_by(STUDY_FIT)
    assert command.startswith("twin calibrate --targets models/van/study_targets.yaml --fit ")
    keys = _header_keys(text)
    assert keys and set(command.split("--fit ")[1].split()[0].split(",")) == keys
    # the Table 1 van with only the fitted keys changed (and the loss model switched on to fit it)
    assert set(changed_keys(van_params, fit)) <= keys | {"motor.loss_source"}
    assert fit.motor_map_path == van_params.motor_map_path
    assert fit.study_figures_path == van_params.study_figures_path
    # the fit is closer to the study's figures than the Table 1 van it started from
    ts = tg.load_targets(STUDY_TARGETS, van_params)
    r_fit, r_t1 = tg.residuals(ts, fit), tg.residuals(ts, van_params)
    assert r_fit @ r_fit < 0.5 * (r_t1 @ r_t1)


def test_report_study_fit_section_savings_are_two_runs_of_the_fit(van_params) -> None:  # noqa: ANN001
    from twin.backward import run_backward
    from twin.config import load_study_figures
    from twin.cycles import load_cycle
    from twin.studies import report

    sf = report.study_fit(van_params)
    fit = load_vehicle(STUDY_FIT)
    for c in report.CYCLES:
        e = {fr: run_backward(fit.with_final_ratio(fr), load_cycle(c), None).summary["energy_battery_terminal_net_wh"]
             for fr in (4.3, 3.54)}
        assert sf["cycles"][c]["saving_wh"] == pytest.approx(e[4.3] - e[3.54], rel=1e-9)
        assert sf["cycles"][c]["saving_pct"] == pytest.approx(100 * (e[4.3] - e[3.54]) / e[3.54], rel=1e-9)
    pairs = report.cycle_pairs(van_params)
    text = " ".join(report.study_fit_text(sf, pairs, load_study_figures(van_params)))
    for c in report.CYCLES:
        assert f"{report.CYCLE_LABEL[c]} {sf['cycles'][c]['saving_wh']:+.1f} Wh" in text
    missed = [r for r in sf["targets"] if abs(r["residual_sigma"]) > 2]
    assert all(r["target"] in text for r in missed) and sf["met_fit"].replace("met: ", "meets ") in text
    assert np.isfinite([r["residual_sigma"] for r in sf["targets"]]).all()
