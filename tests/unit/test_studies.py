"""The studies against independent calculations: sweep, grade generators, steady, top speed, range, executors."""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pytest

from twin.backward import run_backward
from twin.components import build_components
from twin.cycles import Cycle, load_cycle
from twin.errors import TwinInputError
from twin.executor import DaskExecutor, LocalExecutor, SerialExecutor
from twin.physics import vehicle
from twin.studies import grades, parse_ratios, range_test, steady, sweep, topspeed


def _sample_distance_m(cycle: Cycle) -> np.ndarray:
    """Trapezoidal distance of the trace at each sample, written out here (independent of the studies)."""
    t, v = np.asarray(cycle.time_s), np.asarray(cycle.speed_mps)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])


def _trapezoid_cycle(v_top_mps: float = 20.0, accel_mps2: float = 0.3, duration_s: float = 240.0) -> Cycle:
    t = np.arange(0.0, duration_s + 1.0)
    v = np.minimum(np.minimum(t * accel_mps2, v_top_mps), np.maximum(0.0, (duration_s - t) * accel_mps2))
    return Cycle(name="trap", time_s=t, speed_mps=v)


# ----------------------------------------------------------------------------------------------- ratio lists


def test_parse_ratios_range_includes_stop_and_list_keeps_order():
    r = parse_ratios("3.0:5.0:0.05")
    assert len(r) == 41 and r[0] == 3.0 and r[-1] == 5.0 and r[7] == 3.35
    assert parse_ratios("4.3,3.54") == [4.3, 3.54]
    assert parse_ratios("4.3:4.3:0.1") == [4.3]
    # the last value is start + K step with K = floor((stop - start)/step + 1/2): 5.1 is within 0.15 of 5.0
    assert parse_ratios("3.0:5.0:0.3")[-1] == pytest.approx(5.1)
    assert parse_ratios("3.0:5.0:0.4")[-1] == pytest.approx(5.0)


@pytest.mark.parametrize("spec", ["", " ", "5:3:0.1", "3:5:0", "3:5:-0.1", "3:5", "0,4", "-1", "4.3,,3.54", "a",
                                  "3,3", "nan", "0:1:0.5"])
def test_parse_ratios_rejects(spec):
    with pytest.raises(TwinInputError):
        parse_ratios(spec)


# ----------------------------------------------------------------------------------------------- sweep


def test_sweep_point_equals_direct_run(van_params):
    cyc = load_cycle("nedc")
    res = sweep.run_sweep(van_params, [cyc], [3.54, 4.3, 5.0])
    pt = next(p for p in res["cycles"]["nedc"]["points"] if p["fr"] == 4.3)
    direct = run_backward(van_params.with_final_ratio(4.3), cyc).summary
    for key in ("consumption_wh_per_km", "energy_battery_net_wh", "soc_end"):
        assert pt[key] == pytest.approx(direct[key], rel=1e-12, abs=0.0), key
    assert pt["infeasible_s"] == direct["trace"]["infeasible_s"]
    assert pt["feasible"] == (direct["trace"]["infeasible_s"] == 0)


def test_sweep_optimum_is_least_consumption_among_feasible_points(van_params):
    # 72 km/h in 3rd: above fr ~3.92 the motor overspeeds (infeasible, and cheaper because capped)
    cyc = _trapezoid_cycle()
    frs = [round(3.0 + 0.1 * k, 10) for k in range(21)]
    res = sweep.run_sweep(van_params, [cyc], frs, gear_strategy="fixed:3")["cycles"]["trap"]
    frs = sweep.with_study_ratios(frs, (4.3, 3.54))  # the sweep adds the study's axle 3.54 (4.3 is on the grid)
    assert [p["fr"] for p in res["points"]] == frs and 3.54 in frs
    direct = {fr: run_backward(van_params.with_final_ratio(fr), cyc, "fixed:3").summary for fr in frs}
    feas = [fr for fr in frs if direct[fr]["trace"]["infeasible_s"] == 0]
    assert 0 < len(feas) < len(frs)  # the case the rule is for
    expect = min(feas, key=lambda fr: direct[fr]["consumption_wh_per_km"])
    assert res["optimum_fr"] == expect
    cheapest_overall = min(frs, key=lambda fr: direct[fr]["consumption_wh_per_km"])
    assert cheapest_overall not in feas  # a capped (infeasible) point is cheaper, and is not chosen
    assert res["n_feasible"] == len(feas)
    assert [p["comparable"] for p in res["points"]] == [fr in feas for fr in frs]  # some follow: only they compare


def test_sweep_marks_an_optimum_on_the_grids_edge(van_params):
    # WLTC-1 is followed at every ratio and the consumption falls with the ratio: the least is the smallest ratio
    res = sweep.run_sweep(van_params, [load_cycle("wltc1")], [3.6, 3.8, 4.0])["cycles"]["wltc1"]
    assert [p["fr"] for p in res["points"]] == [3.54, 3.6, 3.8, 4.0, 4.3]  # the study's axles added, in order
    assert res["optimum_fr"] == 3.54 and res["optimum_on_edge"] is True and "grid's edge" in res["note"]
    inner = sweep.optimum([{**p, "consumption_wh_per_km": 100.0 + (p["fr"] - 3.8) ** 2} for p in res["points"]])
    assert inner["optimum_fr"] == 3.8 and inner["optimum_on_edge"] is False and "edge" not in inner["note"]
    text = sweep.format_text({"cycles": {"wltc1": res}})
    assert "optimum, at the grid's edge" in text and text.count("the study's axle") == 2


def test_sweep_optimum_when_nothing_feasible():
    """No ratio follows the cycle: the cheaper ratio that drives much less distance is not chosen."""
    pts = [{"fr": 3.0, "consumption_wh_per_km": 100.0, "feasible": False, "infeasible_s": 5.0, "distance_deficit_m": 50.0},
           {"fr": 4.0, "consumption_wh_per_km": 90.0, "feasible": False, "infeasible_s": 9.0, "distance_deficit_m": 400.0},
           {"fr": 5.0, "consumption_wh_per_km": 95.0, "feasible": False, "infeasible_s": 5.0, "distance_deficit_m": 55.0}]
    o = sweep.optimum(pts)
    assert o["closest_fr"] == 5.0 and o["closest_infeasible_s"] == 5.0
    assert o["optimum_fr"] == 5.0 and o["optimum_basis"] == "closest to the trace"
    assert "cannot follow" in o["note"]
    pts[1]["feasible"], pts[1]["infeasible_s"] = True, 0.0
    assert sweep.optimum(pts)["optimum_fr"] == 4.0


# ----------------------------------------------------------------------------------------------- grade generators


def _psi_max_by_interval(params, cycle, fr):
    """eq. 8 per interval, from a flat backward run, written out here."""
    p = params.with_final_ratio(fr)
    s = run_backward(p, cycle.with_grade(0.0)).series
    c = build_components(p)
    w = s["motor_speed_rad_s"]
    power = np.where(s["gear"] > 0, c.drive_torque_limit_nm(w) * w, 0.0)
    psi = vehicle.gradability_rad(p, power, s["speed_mps"], s["accel_mps2"], s["ratio"])
    return np.nan_to_num(psi, nan=0.0)


def test_paper_generator_within_zero_and_psi_max_and_seeded(van_params):
    cyc = load_cycle("wltc3b")
    frs = [4.3, 3.54]
    g1, lim = grades.make_profiles(van_params, cyc, frs, 6, seed=11, generator="paper")
    g2, _ = grades.make_profiles(van_params, cyc, frs, 6, seed=11, generator="paper")
    g3, _ = grades.make_profiles(van_params, cyc, frs, 6, seed=12, generator="paper")
    assert np.array_equal(g1, g2) and not np.array_equal(g1, g3)
    assert g1.shape == (6, len(cyc))
    angle = np.arctan(g1)
    assert angle.min() >= 0.0 and angle.max() <= math.pi / 4 + 1e-12
    for fr in frs:
        psi = np.maximum(_psi_max_by_interval(van_params, cyc, fr), 0.0)
        # a sample touches the intervals on both sides: its angle must fit under both limits
        assert np.all(angle[:, :-1] <= psi[None, :] + 1e-12)
        assert np.all(angle[:, 1:] <= psi[None, :] + 1e-12)
    assert angle.mean() > 0.01  # not degenerate
    standing = np.asarray(cyc.speed_mps) == 0.0
    assert np.all(g1[:, standing & np.r_[standing[1:], True] & np.r_[True, standing[:-1]]] == 0.0)


@pytest.mark.parametrize("height_m", [0.0, 60.0, -40.0, 150.0])
def test_smooth_generator_net_climb_and_rms(height_m):
    cyc = load_cycle("wltc2")
    g = grades.smooth_profiles(cyc, 5, seed=3, rms_grade=0.02, corr_length_m=300.0, net_climb=height_m)
    s = _sample_distance_m(cyc)
    climb = np.trapezoid(g, s, axis=1)  # integral of the grade over distance
    tol = max(0.01 * abs(height_m), 0.5)  # 1 %, or 0.5 m for a level-on-average road
    assert np.all(np.abs(climb - height_m) <= tol), climb
    dev = g - (height_m / s[-1])
    rms = np.sqrt(np.trapezoid(dev ** 2, s, axis=1) / s[-1])
    assert np.all(np.abs(rms - 0.02) < 0.004), rms  # RMS set on the interval grades; sample RMS close
    assert np.array_equal(g, grades.smooth_profiles(cyc, 5, seed=3, rms_grade=0.02, corr_length_m=300.0,
                                                    net_climb=height_m))
    # smooth: neighbouring samples close together in distance differ little
    ds = np.diff(s)
    moving = ds > 5.0
    assert np.max(np.abs(np.diff(g, axis=1)[:, moving] / ds[moving])) < 0.02 / 30.0


def test_smooth_generator_rejects_impossible_climb():
    with pytest.raises(TwinInputError):
        grades.smooth_profiles(load_cycle("nedc"), 2, seed=0, net_climb=5000.0)


def test_profiles_zero_rejected(van_params):
    with pytest.raises(TwinInputError):
        grades.make_profiles(van_params, load_cycle("nedc"), [4.3], 0, seed=1)


def test_grade_runs_same_across_reruns_and_local_pool(van_params):
    cyc = load_cycle("nedc")
    kw = dict(n_profiles=4, seed=5, generator="smooth", net_climb=30.0)
    a = grades.run_grades(van_params, cyc, [4.3, 3.54], executor=SerialExecutor(), **kw)
    b = grades.run_grades(van_params, cyc, [4.3, 3.54], executor=SerialExecutor(), **kw)
    c = grades.run_grades(van_params, cyc, [4.3, 3.54], executor=LocalExecutor(2), **kw)
    assert a["runs"] == b["runs"] == c["runs"]
    assert [r["profile"] for r in a["runs"]] == [0, 0, 1, 1, 2, 2, 3, 3]
    sv = a["savings"][0]["saving_wh"]
    e0 = np.array([r["energy_battery_terminal_net_wh"] for r in a["runs"] if r["fr"] == 4.3])
    e1 = np.array([r["energy_battery_terminal_net_wh"] for r in a["runs"] if r["fr"] == 3.54])
    assert sv["mean"] == pytest.approx(np.mean(e0 - e1), rel=1e-12)
    assert sv["std"] == pytest.approx(np.std(e0 - e1, ddof=1), rel=1e-12)


def test_grade_runs_same_on_dask_cluster(van_params):
    pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed (pip install '.[dask]')")
    from dask.distributed import LocalCluster

    cyc = load_cycle("nedc")
    kw = dict(n_profiles=4, seed=5, generator="smooth", net_climb=30.0)
    ref = grades.run_grades(van_params, cyc, [4.3, 3.54], executor=SerialExecutor(), **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            DaskExecutor(cluster.scheduler_address, timeout_s=20) as ex:
        assert ex.n_workers == 2
        got = grades.run_grades(van_params, cyc, [4.3, 3.54], executor=ex, **kw)
        order = ex.map(_slow_identity, [(k, 0.02 * (5 - k)) for k in range(5)])
    assert got["runs"] == ref["runs"]
    assert order == list(range(5))


# ----------------------------------------------------------------------------------------------- executors


def _slow_identity(k: int, delay_s: float) -> int:
    time.sleep(delay_s)
    return k


def test_local_executor_keeps_argument_order():
    out = LocalExecutor(2).map(_slow_identity, [(k, 0.05 * (4 - k)) for k in range(5)])
    assert out == [0, 1, 2, 3, 4]
    assert LocalExecutor(4).map(_slow_identity, [(7, 0.0)]) == [7]  # one task: in process
    assert LocalExecutor().n_workers >= 1
    with pytest.raises(TwinInputError):
        LocalExecutor(0)


def test_dask_unreachable_address_fails_fast():
    pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed")
    t0 = time.perf_counter()
    with pytest.raises(TwinInputError, match="Dask scheduler"):
        DaskExecutor("tcp://127.0.0.1:9", timeout_s=1.0)
    assert time.perf_counter() - t0 < 5.0


def test_dask_missing_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import of dask.distributed fails
    with pytest.raises(TwinInputError, match=r"pip install '\.\[dask\]'"):
        DaskExecutor("tcp://127.0.0.1:8786")


# ----------------------------------------------------------------------------------------------- steady


def test_steady_energy_matches_hand_calculation(van_params):
    p = van_params
    v_kmh, gear, fr = 60.0, 4, 4.3
    pt = steady.steady_point("backward", p.with_final_ratio(fr), v_kmh, gear)
    assert pt["status"] == "ok"
    # hand calculation from the study's data (Table 1; eq. 1, 2; driveline efficiency eta_g eta_d)
    v = v_kmh / 3.6
    veh, env, dl = p.vehicle, p.environment, p.driveline
    f_road = veh.rolling_resistance_coef * veh.mass_kg * env.gravity_mps2 + 0.5 * env.air_density_kg_m3 * \
        veh.drag_coef * veh.frontal_area_m2 * v ** 2
    t_s = 60.0
    e_wheel_wh = f_road * v * t_s / 3600.0
    assert pt["energy_wheel_wh"] == pytest.approx(e_wheel_wh, rel=1e-9)
    i = dl.gear_ratios[gear - 1] * fr
    eta = dl.gearbox_efficiency * dl.final_drive_efficiency
    w_m = v / veh.wheel_radius_m * i
    t_m = f_road * veh.wheel_radius_m / (i * eta)
    loss_w = float(build_components(p).motor_map.loss_w(np.array([w_m]), np.array([t_m]))[0])
    p_elec_w = f_road * v / eta + loss_w
    # at the pack terminals the battery delivers exactly the electrical power asked for (no limit active)
    assert pt["energy_battery_wh"] == pytest.approx(p_elec_w * t_s / 3600.0, rel=1e-9)
    assert pt["efficiency"] == pytest.approx(f_road * v / p_elec_w, rel=1e-9)
    # in the cells add R i^2 with i = P / V; V between the cut-off and the full-charge open-circuit voltage
    # bounds it; with V ~ 125 V the estimate is within 0.5 % of the cells' energy
    r = p.battery.internal_resistance_ohm
    v_est = 125.0
    e_cells_est = (p_elec_w + r * (p_elec_w / v_est) ** 2) * t_s / 3600.0
    assert pt["energy_cells_wh"] == pytest.approx(e_cells_est, rel=5e-3)


def test_steady_marks_overspeed_and_lists_holding_gears(van_params):
    res = steady.run_steady(van_params, [60.0, 110.0], [4.3])
    by = {(q["speed_kmh"], q["gear"]): q for q in res["points"]}
    assert by[(60.0, 1)]["status"] == "overspeed" and by[(60.0, 1)]["energy_battery_wh"] is None
    assert by[(110.0, 5)]["status"] == "ok"
    assert by[(110.0, 4)]["status"] == "overspeed"  # 110 km/h in 4th at 4.3 turns the motor past its limit
    best = {b["speed_kmh"]: b for b in res["best"]}
    assert best[110.0]["holding_gears"] == [5]
    assert steady.run_steady(van_params, [60.0, 110.0], [4.3], executor=LocalExecutor(2)) == res
    with pytest.raises(TwinInputError):
        steady.run_steady(van_params, [-20.0], [4.3])


# ----------------------------------------------------------------------------------------------- top speed


def test_topspeed_unloaded_5th_is_speed_limit_over_ratio_and_loaded_is_power_balance(van_params):
    p = van_params
    res = topspeed.run_topspeed(p, [4.3, 3.54])
    g5 = next(g for g in res["gears"] if g["fr"] == 4.3 and g["gear"] == 5)
    i5 = p.driveline.gear_ratios[4] * 4.3
    v_hand_mps = p.motor.max_speed_rad_s * p.vehicle.wheel_radius_m / i5
    assert g5["top_speed_unloaded_kmh"] / 3.6 == pytest.approx(v_hand_mps, abs=1.5e-3)  # search grid: 1e-3 m/s
    # loaded: road-load power = peak power x driveline efficiency (constant-power region), cubic solved here
    veh, env, dl = p.vehicle, p.environment, p.driveline
    f0 = veh.rolling_resistance_coef * veh.mass_kg * env.gravity_mps2
    f2 = 0.5 * env.air_density_kg_m3 * veh.drag_coef * veh.frontal_area_m2
    p_avail = p.motor.peak_power_w * dl.gearbox_efficiency * dl.final_drive_efficiency
    roots = np.roots([f2, 0.0, f0, -p_avail])
    v_power = float(max(r.real for r in roots if abs(r.imag) < 1e-9))
    assert g5["top_speed_loaded_kmh"] / 3.6 == pytest.approx(v_power, abs=1.5e-3)
    for g in res["gears"]:
        assert g["top_speed_loaded_kmh"] <= g["top_speed_unloaded_kmh"] + 1e-9
    # gradability curve is eq. 8 at steady speed with the envelope power
    curve = next(c for c in res["gradability"] if c["fr"] == 4.3 and c["gear"] == 1)
    v = np.array(curve["speed_kmh"][:5]) / 3.6
    w = v / veh.wheel_radius_m * dl.gear_ratios[0] * 4.3
    p_env = np.minimum(p.motor.peak_torque_nm * w, p.motor.peak_power_w)
    x = p_env * dl.gearbox_efficiency * dl.final_drive_efficiency / (veh.mass_kg * env.gravity_mps2 * v) \
        - (f0 + f2 * v ** 2) / (veh.mass_kg * env.gravity_mps2)
    np.testing.assert_allclose(np.array(curve["grade_pct"][:5]), 100 * np.tan(np.arcsin(x)), rtol=1e-9)


# ----------------------------------------------------------------------------------------------- range


def test_range_distance_energy_and_long_trace(van_params):
    cyc = load_cycle("wltc3b")
    t0 = time.perf_counter()
    r = range_test.run_range(van_params, cyc)
    assert time.perf_counter() - t0 < 2.0  # target < 1 s (margin for a loaded machine)
    # the distance the van drives in one repetition (the backward model drives the trace it can follow)
    from twin.backward import run_backward

    one = run_backward(van_params, cyc)
    d_cycle_km = one.summary["distance_km"]
    done = [x for x in r["repetitions"] if x["completed"]]
    assert len(done) == r["repetitions_completed"] and r["end_time_in_repetition_s"] is not None
    for x in done:
        assert x["distance_km"] == pytest.approx(d_cycle_km, rel=1e-12)
    # partial distance = trace distance up to the end time, integrated here from the cycle samples
    t_end = r["end_time_in_repetition_s"]
    keep = one.series["time_s"] < t_end
    partial_km = float((one.series["speed_mps"] * one.series["dt_s"])[keep].sum()) / 1000.0
    assert r["partial_distance_km"] == pytest.approx(partial_km, rel=1e-9)
    assert r["range_km"] == pytest.approx(r["repetitions_completed"] * d_cycle_km + partial_km, rel=1e-12)
    assert r["consumption_wh_per_km"] * r["range_km"] == pytest.approx(r["usable_energy_wh"], rel=1e-12)
    # consumption per repetition x range ~ usable energy: 3 % (the first repetition, at full charge, regenerates
    # less; the partial one lacks the Extra-High phase)
    mean_cons = np.mean([x["consumption_wh_per_km"] for x in done])
    assert mean_cons * r["range_km"] == pytest.approx(r["usable_energy_wh"], rel=0.03)
    assert r["usable_energy_wh"] < van_params.battery.rated_energy_kwh * 1000.0
    assert r["end_reason"] != "max repetitions reached"
    # one long concatenated trace, run once, ends at the same place (independent of the chunking)
    n = r["repetitions_completed"] + 2
    t = np.concatenate([cyc.time_s] + [cyc.time_s[1:] + k * cyc.duration_s for k in range(1, n)])
    v = np.concatenate([cyc.speed_mps] + [cyc.speed_mps[1:]] * (n - 1))
    s = run_backward(van_params, Cycle(name="long", time_s=t, speed_mps=v), "schedule").series
    stop = s["battery_under_voltage"] | ~s["battery_feasible"] | s["battery_over_current"] | \
        (s["battery_soc"] <= van_params.battery.soc_min)
    k = int(np.argmax(stop))
    assert stop.any()
    assert r["range_km"] == pytest.approx(float((s["speed_mps"][:k] * s["dt_s"][:k]).sum()) / 1000.0, rel=1e-3)
    e_cells = float((s["battery_internal_power_w"][:k] * s["dt_s"][:k]).sum()) / 3600.0
    assert r["usable_energy_cells_wh"] == pytest.approx(e_cells, rel=1e-3)
