"""Backward model: wheel energy vs an independent loop, energy audit, feasibility reporting, sweeps."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import write_cycle_csv
from twin.backward import run_backward, sweep_backward
from twin.config import apply_overrides
from twin.cycles import Cycle, load_cycle

UNIT_MASS_FACTOR = ["vehicle.mass_factor_wheels=1.0", "vehicle.mass_factor_motor_coef=0.0"]


def _plain_loop_wheel_energy_wh(t, v_mps, m, mu, g, rho, cd, area):
    """Positive and negative wheel energy, written out second by second (no project functions)."""
    pos = neg = 0.0
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        vbar = 0.5 * (v_mps[k] + v_mps[k + 1])
        a = (v_mps[k + 1] - v_mps[k]) / dt
        f = (mu * m * g if vbar > 0 else 0.0) + 0.5 * rho * cd * area * vbar * vbar + m * a
        e = f * vbar * dt
        if e > 0:
            pos += e
        else:
            neg += e
    return pos / 3600.0, neg / 3600.0


def _road_inputs(p):  # noqa: ANN001, ANN202
    """The shipped van's mass, rolling and drag data for the hand-written loop."""
    v, e = p.vehicle, p.environment
    return v.mass_kg, v.rolling_resistance_coef, e.gravity_mps2, e.air_density_kg_m3, v.drag_coef, v.frontal_area_m2


@pytest.mark.parametrize("name", ["nedc", "wltc2", "wltc3b"])
def test_wheel_energy_demand_matches_independent_loop(van_params, name):
    """Demand at the wheels with mass factor 1 equals a hand-written loop to 0.1 %."""
    p = apply_overrides(van_params, UNIT_MASS_FACTOR)
    cyc = load_cycle(name)
    res = run_backward(p, cyc)
    pos, _ = _plain_loop_wheel_energy_wh(cyc.time_s, cyc.speed_mps, *_road_inputs(van_params))
    assert res.summary["backward"]["energy_wheel_demand_positive_wh"] == pytest.approx(pos, rel=1e-3)


def test_wheel_energy_achieved_on_feasible_cycle(van_params, tmp_path):
    """On the urban part of NEDC (which the van can follow) achieved = demand = the loop, 0.1 %."""
    nedc = load_cycle("nedc")
    keep = nedc.time_s <= 780.0
    path = write_cycle_csv(tmp_path / "ece.csv", nedc.time_s[keep], nedc.speed_kph[keep])
    cyc = load_cycle(path)
    p = apply_overrides(van_params, UNIT_MASS_FACTOR)
    res = run_backward(p, cyc)
    pos, neg = _plain_loop_wheel_energy_wh(cyc.time_s, cyc.speed_mps, *_road_inputs(van_params))
    assert res.summary["trace"]["infeasible_s"] == 0
    assert res.summary["energy_wheel_positive_wh"] == pytest.approx(pos, rel=1e-3)
    assert res.summary["energy_wheel_negative_wh"] == pytest.approx(neg, rel=1e-3)


@pytest.mark.parametrize("name", ["nedc", "wltc1", "wltc2", "wltc3a", "wltc3b"])
@pytest.mark.parametrize("fr", [4.3, 3.54])
def test_energy_audit_closes(van_params, name, fr):
    """Battery energy = wheel + driveline + motor + battery + friction + motor-side inertia, 0.01 %."""
    res = run_backward(van_params.with_final_ratio(fr), load_cycle(name))
    s = res.summary
    rhs = (s["energy_wheel_positive_wh"] + s["energy_wheel_negative_wh"] + sum(s["losses_wh"].values())
           + s["backward"]["motor_side_inertia_wh"])
    assert s["energy_battery_net_wh"] == pytest.approx(rhs, rel=1e-4)
    assert abs(s["audit_residual_pct"]) < 0.01
    # every loss is a dissipation
    assert all(v >= 0.0 for v in s["losses_wh"].values())


def test_audit_terms_per_sample(van_params):
    """The power terms add up sample by sample, not only in total."""
    r = run_backward(van_params, load_cycle("wltc3b")).series
    lhs = r["battery_internal_power_w"]
    rhs = (r["wheel_power_w"] + r["driveline_loss_w"] + r["motor_loss_w"] + r["battery_loss_w"]
           + r["friction_brake_loss_w"] + r["motor_side_inertia_power_w"])
    np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-6)


def test_infeasible_trace_reported(van_params, tmp_path):
    """A 150 km/h plateau is beyond the van: the seconds are counted and the energy uses capped torque."""
    t = np.arange(0, 201, 1.0)
    v = np.clip(t * 3.0, 0, 150.0)
    v[-30:] = np.linspace(150, 0, 30)
    cyc = load_cycle(write_cycle_csv(tmp_path / "fast.csv", t, v))
    s = run_backward(van_params, cyc, "schedule").summary
    assert s["trace"]["infeasible_s"] > 60
    assert s["backward"]["trace"]["max_shortfall_kw"] > 5.0
    assert s["warnings"] and "cannot follow" in s["warnings"][0]
    assert s["energy_wheel_positive_wh"] < s["backward"]["energy_wheel_demand_positive_wh"]
    assert abs(s["audit_residual_pct"]) < 0.01


def test_motor_within_envelope(van_params):
    """The motor never exceeds its torque envelope, whatever the trace asks."""
    from twin.components import build_components

    r = run_backward(van_params, load_cycle("wltc3b")).series
    c = build_components(van_params)
    lim = c.drive_torque_limit_nm(r["motor_speed_rad_s"])
    assert np.all(r["motor_torque_nm"] <= lim + 1e-9)
    assert np.all(r["motor_torque_nm"] >= -c.regen_torque_limit_nm(r["motor_speed_rad_s"]) - 1e-9)


def test_soc_never_above_max_and_falls(van_params):
    """Starting full, the battery never charges above soc_max; SOC end < start."""
    s = run_backward(van_params, load_cycle("nedc"))
    assert s.series["battery_soc"].max() <= van_params.battery.soc_max + 1e-9
    assert s.summary["soc_end"] < s.summary["soc_start"]


@pytest.mark.parametrize("name", ["wltc2", "nedc"])
def test_sweep_matches_single_runs(van_params, name):
    """The ratio-vectorised sweep gives the same numbers as separate runs, in every block of rows."""
    from twin.backward import SWEEP_BLOCK_SAMPLES

    cyc = load_cycle(name)
    frs = list(np.linspace(3.0, 5.0, 30))
    assert len(frs) > SWEEP_BLOCK_SAMPLES // (len(cyc.time_s) - 1)  # more than one block
    sw = sweep_backward(van_params, cyc, np.array(frs))
    for fr, s in list(zip(frs, sw))[::4]:
        one = run_backward(van_params.with_final_ratio(fr), cyc).summary
        assert s["energy_battery_net_wh"] == pytest.approx(one["energy_battery_net_wh"], rel=1e-12)
        assert s["trace"]["infeasible_s"] == one["trace"]["infeasible_s"]


def test_deterministic(van_params):
    """Same inputs, identical numbers."""
    a = run_backward(van_params, load_cycle("wltc3b")).series
    b = run_backward(van_params, load_cycle("wltc3b")).series
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_shorter_ratio_saves_energy_on_urban_nedc(van_params):
    """The study's headline on the part of NEDC both axles can follow (the four ECE cycles, same
    prescribed gears, same wheel energy): 3.54 needs less battery energy than 4.3."""
    from twin.cycles import Cycle

    n = load_cycle("nedc")
    k = n.time_s <= 780.0
    ece = Cycle("nedc", n.time_s[k], n.speed_mps[k], gears=n.gears)
    a = run_backward(van_params.with_final_ratio(4.3), ece).summary
    b = run_backward(van_params.with_final_ratio(3.54), ece).summary
    assert a["trace"]["infeasible_s"] == 0 and b["trace"]["infeasible_s"] == 0
    assert b["energy_wheel_positive_wh"] == pytest.approx(a["energy_wheel_positive_wh"], rel=1e-9)
    assert b["energy_battery_net_wh"] < a["energy_battery_net_wh"]


def _driven_speeds_rk4(p, v_ref_mps, dt_s=1e-3, gears=None):  # noqa: ANN001, ANN202
    """The speed samples the van `p` drives on a 1 Hz trace (mass factor 1): each second, the trace's next
    sample or, if it cannot get there, where full power in its best gear (or the given gear of each
    second, 0 = neutral) takes it (RK4, 1 ms steps), written out from the parameter values and the motor
    envelope with its 2 % taper above the speed limit (no project functions)."""
    m, mu, g, rho, cd, area = _road_inputs(p)
    r = p.vehicle.wheel_radius_m
    ratios = [x * p.driveline.final_drive_ratio for x in p.driveline.gear_ratios]
    eta = p.driveline.gearbox_efficiency * p.driveline.final_drive_efficiency
    t_peak, p_peak, w_max = p.motor.peak_torque_nm, p.motor.peak_power_w, p.motor.max_speed_rad_s

    def accel(u, allowed):
        best = 0.0 if not allowed else -1e9
        for i in allowed:
            w = u * i / r
            t_m = t_peak if w * t_peak <= p_peak else p_peak / w
            if w > w_max:
                t_m = p_peak / w_max * max(0.0, 1.0 - (w - w_max) / (0.02 * w_max))
            best = max(best, t_m * i * eta / r)
        return (best - mu * m * g - 0.5 * rho * cd * area * u * u) / m

    out = [float(v_ref_mps[0])]
    for k, target in enumerate(v_ref_mps[1:]):
        u = out[-1]
        allowed = ratios if gears is None else ([ratios[gears[k] - 1]] if gears[k] else [])
        for _ in range(int(round(1.0 / dt_s))):
            k1 = accel(u, allowed)
            k2 = accel(u + 0.5 * dt_s * k1, allowed)
            k3 = accel(u + 0.5 * dt_s * k2, allowed)
            k4 = accel(u + dt_s * k3, allowed)
            u += dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(max(0.0, min(u, float(target))))
    return np.array(out)


def test_catch_up_is_full_power_until_back_on_the_trace(van_params, tmp_path):
    """A trace that asks for 0 -> 90 km/h in 10 s, holds 90, brakes and again asks for 50 -> 100 km/h
    in 5 s: where the van cannot follow it drives at full power until it is back on the trace. Driven
    speed against a hand-written loop with RK4 (1 ms), 0.001 km/h (measured: 3e-4 km/h with the 0.1 m/s table)."""
    t = np.arange(0.0, 121.0)
    v_kph = np.interp(t, [0, 10, 50, 60, 70, 75, 110, 120], [0, 90, 90, 50, 50, 100, 100, 0])
    cyc = load_cycle(write_cycle_csv(tmp_path / "launch.csv", t, v_kph))
    p = apply_overrides(van_params, UNIT_MASS_FACTOR)
    res = run_backward(p, cyc, "schedule")
    expected_kph = _driven_speeds_rk4(p, v_kph / 3.6) * 3.6
    np.testing.assert_allclose(res.series["speed_mps"] * 3.6, 0.5 * (expected_kph[1:] + expected_kph[:-1]), atol=1e-3)
    s = res.summary
    behind = v_kph - expected_kph
    assert s["backward"]["trace"]["off_trace_s"] > 20 and behind.max() > 10.0  # the case is not trivial
    assert s["trace"]["max_behind_kmh"] == pytest.approx(float(behind.max()), abs=1e-3)


def test_regeneration_cut_back_to_the_charge_limit(van_params):
    """Hard braking at speed on WLTC-3b offers more charge than the pack takes below its 140 V maximum:
    there the motor regenerates exactly what the battery takes (terminal power = motor electrical power
    at every step, 1e-9), the pack sits at its voltage limit, and the friction brakes take the rest."""
    r = run_backward(van_params, load_cycle("wltc3b")).series
    np.testing.assert_allclose(r["motor_power_elec_w"], r["battery_terminal_power_w"], rtol=1e-9, atol=1e-6)
    cut = (r["regen_allowed"] > 0.0) & (r["regen_allowed"] < 1.0)
    assert cut.sum() >= 5
    np.testing.assert_allclose(r["battery_voltage_v"][cut], van_params.battery.max_voltage_v, rtol=1e-9)
    assert np.all(r["battery_current_a"][cut] < 0.0)
    assert np.all(r["friction_brake_loss_w"][cut] > 0.0)


def test_catch_up_in_the_prescribed_nedc_gears(van_params):
    """On NEDC the van cannot hold the 120 km/h part in the prescribed 5th gear: the driven trace there
    against the hand-written RK4 loop in the prescribed gear of each second, 0.001 km/h."""
    from twin.gears import nedc_gear_schedule

    cyc = load_cycle("nedc")
    t = cyc.time_s
    keep = t >= 1080.0  # the end of the EUDC (from 90 km/h on), where the van falls behind
    gears = nedc_gear_schedule(t[:-1] + 0.5)
    p = apply_overrides(van_params, UNIT_MASS_FACTOR)
    res = run_backward(p, cyc, "nedc")
    start = int(np.flatnonzero(keep)[0])
    expected_kph = _driven_speeds_rk4(p, cyc.speed_mps[start:], gears=gears[start:].tolist()) * 3.6
    got_kph = res.series["speed_mps"][start:] * 3.6
    np.testing.assert_allclose(got_kph, 0.5 * (expected_kph[1:] + expected_kph[:-1]), atol=1e-3)
    assert float(np.max(cyc.speed_kph[start:] - expected_kph)) > 5.0  # the case is not trivial


def test_top_speed_at_the_motor_speed_limit_is_one_the_motor_holds(van_params, tmp_path):
    """With final ratio 4.6 the 5th gear reaches the motor's speed limit (386 rad/s, 2 % taper) below the
    power-limited top speed: on a 150 km/h plateau the van settles where the tapered torque meets the road
    load (hand-written RK4 loop, 0.01 km/h), and the motor holds that speed (no torque shortfall)."""
    t = np.arange(0.0, 241.0)
    v_kph = np.minimum(t * 4.0, 150.0)
    v_kph[-20:] = np.linspace(150.0, 0.0, 20)
    cyc = load_cycle(write_cycle_csv(tmp_path / "plateau.csv", t, v_kph))
    p = apply_overrides(van_params, UNIT_MASS_FACTOR).with_final_ratio(4.6)
    res = run_backward(p, cyc, "schedule").series
    expected_kph = _driven_speeds_rk4(p, v_kph / 3.6) * 3.6
    plateau = slice(150, 215)  # settled at the top speed
    np.testing.assert_allclose(res["speed_mps"][plateau] * 3.6,
                               0.5 * (expected_kph[1:] + expected_kph[:-1])[plateau], atol=0.01)
    assert np.max(res["shortfall_torque_nm"][plateau]) < 1e-3


def test_graded_sweep_matches_single_runs(van_params):
    """On a 2 % grade the catch-up is stepped (row by row in a run, across rows in a sweep): same numbers."""
    cyc = load_cycle("wltc3b").with_grade(0.02)
    frs = [3.0, 3.54, 4.3]
    sw = sweep_backward(van_params, cyc, np.array(frs))
    for fr, s in zip(frs, sw):
        one = run_backward(van_params.with_final_ratio(fr), cyc).summary
        assert one["backward"]["trace"]["off_trace_s"] > 100  # the catch-up is exercised
        assert s["energy_battery_net_wh"] == pytest.approx(one["energy_battery_net_wh"], rel=1e-12)
        assert s["distance_km"] == pytest.approx(one["distance_km"], rel=1e-12)


def _steady_shift_run(van_params, gears, dt_s=0.05, v_mps=8.0):
    """Backward run at a constant speed on a fine step with given gears (the trace of a forward replay)."""
    n = len(gears)
    t = np.arange(n + 1) * dt_s
    return run_backward(van_params, Cycle("steady", t, np.full(n + 1, v_mps)), repair=False,
                        gears=np.asarray(gears))


def test_shift_gap_synchronises_the_rotor_at_a_steady_rate(van_params):
    """A 0.5-s shift 2 -> 3 at 8 m/s on a 50-ms step: in the gap the motor alone turns the rotor from the
    2nd-gear to the 3rd-gear speed at the steady torque J (w3 - w2) / 0.5 s, its work over the gap is the
    rotor's kinetic-energy change 1/2 J (w3^2 - w2^2), and the first interval in 3rd needs no more torque
    than the steady ones after it (no speed jump left at the engagement)."""
    from twin.components import build_components

    c = build_components(van_params)
    gears = [2] * 20 + [0] * 10 + [3] * 20
    s = _steady_shift_run(van_params, gears).series
    j_m = c.inertias.motor_side_kg_m2
    w2, w3 = (8.0 / van_params.vehicle.wheel_radius_m * c.ratios[g - 1] for g in (2, 3))
    gap = slice(20, 30)
    assert s["motor_torque_nm"][gap] == pytest.approx(np.full(10, j_m * (w3 - w2) / 0.5), rel=1e-9)
    work_j = float(np.sum(s["motor_torque_nm"][gap] * s["motor_speed_rad_s"][gap]) * 0.05)
    assert work_j == pytest.approx(0.5 * j_m * (w3**2 - w2**2), rel=1e-9)
    assert s["motor_speed_rad_s"][30] == pytest.approx(w3, rel=1e-12)
    assert s["motor_torque_nm"][30] == pytest.approx(s["motor_torque_nm"][35], rel=1e-9)


def test_neutral_without_a_gear_to_come_spins_the_rotor_down(van_params):
    """Neutral for longer than a shift: the motor brakes the rotor with -J w / gears.neutral_spin_down_s held over
    each interval (the forward model's law), so after k 50-ms steps w = w2 (1 - 0.05 s / 1 s)^k; on a 1-s
    step the rotor is at rest after the first neutral interval."""
    from twin.components import build_components

    c = build_components(van_params)
    w2 = 8.0 / van_params.vehicle.wheel_radius_m * c.ratios[1]
    s = _steady_shift_run(van_params, [2] * 20 + [0] * 40 + [3] * 20).series
    f = 1.0 - 0.05 / van_params.gears.neutral_spin_down_s
    k = np.arange(40)
    w_end = w2 * f ** (k + 1)
    assert s["motor_speed_rad_s"][20:60] == pytest.approx(0.5 * (w2 * f**k + w_end), rel=1e-9)
    s1 = _steady_shift_run(van_params, [2] * 5 + [0] * 3 + [3] * 5, dt_s=1.0).series
    assert s1["motor_speed_rad_s"][5] == pytest.approx(0.5 * w2, rel=1e-12)
    assert np.all(s1["motor_speed_rad_s"][6:8] == 0.0)


def test_regeneration_fade_acts_on_the_rotor_inertia_too(van_params):
    """Braking in 1st gear from 12 to 0 km/h on a 50-ms step: the fade (1 above 10 km/h, 0 below 3 km/h,
    linear between, computed here by hand) scales the whole motor torque, the rotor's own inertia torque
    included, against the same run with the fade switched off; below 3 km/h the motor is at zero torque
    (the friction brakes take the rotor's energy through the gearbox, as in the forward model). The pack
    starts at 60 % so that it takes every charge offered."""
    van_params = apply_overrides(van_params, ["battery.soc_initial=0.6"])
    t = np.arange(0.0, 4.0 + 1e-9, 0.05)
    v_kph = np.maximum(12.0 - 3.0 * t, 0.0)
    cyc = Cycle("stop", t, v_kph / 3.6)
    gears = np.ones(t.size - 1, dtype=int)
    faded = run_backward(van_params, cyc, repair=False, gears=gears).series
    flat = apply_overrides(van_params, ["braking.regen_fade_start_kph=0", "braking.regen_fade_end_kph=0"])
    full = run_backward(flat, cyc, repair=False, gears=gears).series
    v_mean_kph = 0.5 * (v_kph[:-1] + v_kph[1:])
    fade = np.clip((v_mean_kph - 3.0) / (10.0 - 3.0), 0.0, 1.0)
    braking = v_mean_kph > 0.2
    assert np.all(full["motor_torque_nm"][braking] < 0.0)
    assert faded["motor_torque_nm"][braking] == pytest.approx(fade[braking] * full["motor_torque_nm"][braking],
                                                              rel=1e-9, abs=1e-12)
    assert np.all(faded["motor_torque_nm"][v_mean_kph < 3.0] == 0.0)


def test_the_road_load_law_is_one_law_on_floats_and_arrays_and_continuous_at_standstill():
    """`absorber_force_n` (forward, floats) and `road_load_force_n` (backward, arrays) are the same
    equation: element by element over -2..40 m/s and through the standstill ramp, to 1e-12 N; and the
    force is continuous at v = 0 (a hand value: f0 v / standstill at v = standstill / 4)."""
    from twin.physics.road_load import RoadLoadCoefficients, absorber_force_n, road_load_force_n

    c = RoadLoadCoefficients(150.0, 2.0, 0.45, 0.05)
    v = np.concatenate([np.linspace(-2.0, 40.0, 4201), np.linspace(-0.06, 0.06, 241), [1e-14, -1e-14, 0.0]])
    arr = road_load_force_n(v, c)
    flt = np.array([absorber_force_n(float(x), c, c.standstill_mps) for x in v])
    assert np.max(np.abs(arr - flt)) < 1e-12
    assert abs(road_load_force_n(1e-14, c) - 0.0) < 1e-9
    assert road_load_force_n(0.0125, c) == pytest.approx(150.0 * 0.25 + 2.0 * 0.0125 + 0.45 * 0.0125**2, rel=1e-12)
    bare = RoadLoadCoefficients(150.0, 2.0, 0.45)
    assert road_load_force_n(0.0125, bare) == pytest.approx(150.0 + 2.0 * 0.0125 + 0.45 * 0.0125**2, rel=1e-12)
