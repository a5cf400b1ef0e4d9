"""Scalar targets (twin.lab.targets): a bad targets file is one line; each kind's model value against an
independent calculation; the residual of one-sided targets; the study's targets cover every figure."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from twin.lab import targets as tg
from twin.backward import run_backward
from twin.config import apply_overrides, load_vehicle
from twin.cycles import load_cycle
from twin.errors import TwinInputError
from twin.runs import constant_speed_cycle
from twin.units import J_TO_WH, MPS_TO_KPH

GOOD = {"kind": "saving_wh", "cycle": "nedc", "fr_from": 4.3, "fr_to": 3.54, "value": 10.0, "sigma": 5.0}


def _load(tmp_path, data, params=None):  # noqa: ANN001, ANN202
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump(data))
    return tg.load_targets(path, params)


@pytest.mark.parametrize("change,needle", [
    ({"kind": "energy_kwh"}, "target 1: unknown kind 'energy_kwh' (known: cycle_energy_wh"),
    ({"fr_to": None}, "missing field 'fr_to'"),
    ({"value": "ten"}, "value must be a number, got 'ten'"),
    ({"value": True}, "value must be a number, got True"),
    ({"sigma": 0.0}, "sigma must be > 0, got 0"),
    ({"sigma": -1.0}, "sigma must be > 0, got -1"),
    ({"colour": "red"}, "unknown field 'colour'"),
    ({"figure": ["saving_wh", "nedc"]}, "give exactly one of 'value' and 'figure'"),
    ({"fr_to": 4.3}, "fr_from and fr_to must differ"),
    ({"cycle": "nedcc"}, "nedcc"),
    ({"side": "above"}, "side must be one of equal, at_most, at_least, within"),
    ({"side": "within"}, "side 'within' needs a value [low, high]"),
])
def test_a_bad_target_is_one_line(change, needle, tmp_path) -> None:  # noqa: ANN001
    t = {**GOOD, **change}
    t = {k: v for k, v in t.items() if v is not None}
    with pytest.raises(TwinInputError) as exc:
        _load(tmp_path, {"targets": [t]})
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_bad_files_and_references(tmp_path, van_params) -> None:  # noqa: ANN001
    with pytest.raises(TwinInputError, match="'targets' must be a non-empty list"):
        _load(tmp_path, {"targets": []})
    with pytest.raises(TwinInputError, match="unknown key 'target'"):
        _load(tmp_path, {"target": [GOOD]})
    ref = {k: v for k, v in GOOD.items() if k != "value"} | {"figure": ["saving_wh", "nedc"]}
    with pytest.raises(TwinInputError, match="'figure' needs 'figures_file'"):
        _load(tmp_path, {"targets": [ref]})
    figs = str(van_params.study_figures_path)
    with pytest.raises(TwinInputError, match="no key 'wltc1'"):
        _load(tmp_path, {"figures_file": figs, "targets": [ref | {"figure": ["saving_wh", "wltc1"]}]})
    with pytest.raises(TwinInputError, match="'colour' is not an entry"):
        _load(tmp_path, {"figures_file": figs, "targets": [ref | {"figure": "colour"}]})
    gear = {"kind": "top_speed_kmh", "fr": 4.3, "gear": 6, "value": 100.0, "sigma": 1.0}
    with pytest.raises(TwinInputError, match="gear 6 does not exist"):
        _load(tmp_path, {"targets": [gear]}, van_params)
    # a reference takes the figure's value (the study-figures file is the one home of the number)
    ts = _load(tmp_path, {"figures_file": figs, "targets": [ref]})
    assert ts.targets[0].lo == ts.targets[0].hi == 10.76


def test_residuals_of_two_sided_and_one_sided_targets(tmp_path) -> None:  # noqa: ANN001
    ts = _load(tmp_path, {"targets": [GOOD, {**GOOD, "side": "at_most"}, {**GOOD, "side": "at_least"},
                                      {**GOOD, "side": "within", "value": [4.0, 12.0]}]})
    eq, at_most, at_least, within = ts.targets
    assert eq.residual(13.0) == pytest.approx(0.6) and eq.residual(7.0) == pytest.approx(-0.6)
    assert at_most.residual(7.0) == 0.0 and at_most.residual(13.0) == pytest.approx(0.6)
    assert at_least.residual(13.0) == 0.0 and at_least.residual(7.0) == pytest.approx(-0.6)
    assert within.residual(8.0) == 0.0 and within.residual(2.0) == pytest.approx(-0.4)
    assert within.residual(15.0) == pytest.approx(0.6)
    assert eq.residual(None) == tg.NOT_EVALUABLE_SIGMA
    assert [tg.met_text(r) for r in (0.0, -1.0, 1.5, -2.5)] == ["1 sigma", "1 sigma", "2 sigma", "no"]


def test_cycle_targets_equal_the_backward_runs(tmp_path, van_params) -> None:  # noqa: ANN001
    """Energy, SOC and the savings against two backward runs of the cycle, done here independently."""
    ts = _load(tmp_path, {"targets": [
        {"kind": "cycle_energy_wh", "cycle": "nedc", "fr": 3.54, "value": 1.0, "sigma": 1.0},
        {"kind": "soc_end_pct", "cycle": "nedc", "fr": 4.3, "value": 1.0, "sigma": 1.0},
        {**GOOD},
        {**GOOD, "kind": "saving_pct"}]})
    cyc = load_cycle("nedc")
    runs = {fr: run_backward(van_params.with_final_ratio(fr), cyc, None) for fr in (4.3, 3.54)}
    # energy at the terminals: the integral of V i over the run
    e = {fr: float(np.sum(r.series["battery_terminal_power_w"] * r.series["dt_s"])) * J_TO_WH
         for fr, r in runs.items()}
    got = tg.model_values(ts, van_params)
    assert got[0] == pytest.approx(e[3.54], rel=1e-9)
    assert got[1] == pytest.approx(100.0 * runs[4.3].summary["soc_end"], rel=1e-12)
    assert got[2] == pytest.approx(e[4.3] - e[3.54], rel=1e-6)
    assert got[3] == pytest.approx(100.0 * (e[4.3] - e[3.54]) / e[3.54], rel=1e-6)


def test_efficiency_target_against_the_run_series(tmp_path, van_params) -> None:  # noqa: ANN001
    """Wheel energy / terminal energy of one minute at 70 km/h, integrated here from the run's series;
    a gear list takes the most efficient gear."""
    ts = _load(tmp_path, {"targets": [
        {"kind": "efficiency_pct", "speed_kmh": 70, "gear": 4, "fr": 4.3, "value": 80.0, "sigma": 1.0},
        {"kind": "efficiency_pct", "speed_kmh": 70, "gear": [3, 4, 5], "fr": 4.3, "value": 80.0, "sigma": 1.0}]})
    eff = {}
    for g in (3, 4, 5):
        s = run_backward(van_params, constant_speed_cycle(70.0), f"fixed:{g}").series
        wheel = np.sum(np.maximum(s["wheel_power_w"], 0.0) * s["dt_s"])
        eff[g] = 100.0 * wheel / np.sum(s["battery_terminal_power_w"] * s["dt_s"])
    got = tg.model_values(ts, van_params)
    assert got[0] == pytest.approx(eff[4], rel=1e-6)
    assert got[1] == pytest.approx(max(eff.values()), rel=1e-6)


def test_top_speed_targets_against_the_force_balance(tmp_path, van_params) -> None:  # noqa: ANN001
    """Unloaded: the motor's speed limit, omega_max r / (i_5 i_fr); loaded: available force = road load."""
    from twin.components import build_components
    from twin.physics.road_load import road_load_force_n
    from twin.powertrain import wheel_force_available_n

    p = van_params
    light = apply_overrides(p, ["road_load.f2_n_per_mps2=0.2"])  # light enough for the speed limit in 5th
    ts = _load(tmp_path, {"targets": [
        {"kind": "top_speed_kmh", "fr": 3.54, "gear": 5, "loaded": False, "value": 1.0, "sigma": 1.0},
        {"kind": "top_speed_kmh", "fr": 4.3, "gear": "best", "value": 1.0, "sigma": 1.0},
        {"kind": "top_speed_kmh", "fr": 4.3, "gear": 5, "value": 1.0, "sigma": 1.0}]})
    unloaded, best, fifth = tg.model_values(ts, p)
    i5 = p.driveline.gear_ratios[-1] * 3.54
    assert unloaded == pytest.approx(p.motor.max_speed_rad_s * p.vehicle.wheel_radius_m / i5 * MPS_TO_KPH, rel=1e-12)
    c = build_components(p)
    v = best / MPS_TO_KPH
    balance = [wheel_force_available_n(p, np.array([v]), float(i))[0] - road_load_force_n(np.array([v]), c.road)[0]
               for i in c.ratios]
    assert min(abs(b) for b in balance) < 0.01  # N: the power-limited top speed sits on the force balance
    assert best == pytest.approx(fifth)
    v_light = tg.model_values(ts, light)[2]
    assert v_light == pytest.approx(p.motor.max_speed_rad_s * p.vehicle.wheel_radius_m
                                    / (p.driveline.gear_ratios[-1] * 4.3) * MPS_TO_KPH, rel=1e-12)


def test_study_targets_cover_every_figure_with_a_source(van_params) -> None:  # noqa: ANN001
    from twin.resources import study_targets_path

    ts = tg.load_targets(study_targets_path(), van_params)
    raw = yaml.safe_load(van_params.study_figures_path.read_text(encoding="utf-8"))
    used = {t.figure[0] for t in ts.targets} | {e["figure"] for e in ts.not_used}
    assert used == set(raw), f"figures neither a target nor in not_used: {sorted(set(raw) - used)}"
    assert all(t.source and t.sigma > 0 and t.figure for t in ts.targets)
    kinds = {t.kind for t in ts.targets}
    assert {"top_speed_kmh", "soc_end_pct", "saving_wh", "saving_pct", "efficiency_pct"} <= kinds
    assert all(math.isfinite(x) for x in tg.residuals(ts, van_params))
