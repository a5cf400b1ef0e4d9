"""`twin check`: derived figures of a parameter set and the conflicts in the study's data.

Every figure is computed with the `twin.physics` functions; nothing here is a new equation except
the searches (top speed = the largest speed at which the envelope still covers the road load).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.components import build_components
from twin.config import VehicleParams, load_study_figures
from twin.physics import vehicle
from twin.powertrain import top_speed_mps, wheel_force_available_n
from twin.units import KPH_TO_MPS, MPS_TO_KPH, RAD_S_TO_RPM
from twin.lab.wltc import class_by_pmr, pmr_w_per_kg


BASE_SPEED_REL_TOL = 0.01
"""`motor.loss_model.base_speed_rad_s` may differ from peak_power_w / peak_torque_nm by this fraction (the
file rounds it to 188.5 rad/s) before `twin check` names it a conflict."""


def derived_figures(p: VehicleParams) -> dict[str, Any]:
    """The numbers `twin check` prints (also returned as JSON)."""
    c = build_components(p)
    f0, f1, f2 = c.road.f0_n, c.road.f1_n_per_mps, c.road.f2_n_per_mps2
    pmr = pmr_w_per_kg(p)  # peak power / (mass - driver), GTR 15 Annex 1 §2
    gears = []
    for k, i in enumerate(c.ratios, start=1):
        gears.append({
            "gear": k,
            "overall_ratio": float(i),
            "mass_factor": float(vehicle.mass_factor(i, p.vehicle.mass_factor_wheels, p.vehicle.mass_factor_motor_coef)),
            "top_speed_loaded_kmh": top_speed_mps(p, float(i), loaded=True) * MPS_TO_KPH,
            "top_speed_unloaded_kmh": top_speed_mps(p, float(i), loaded=False) * MPS_TO_KPH,
            "max_wheel_force_n": float(wheel_force_available_n(p, np.array([0.1]), float(i))[0]),
        })
    stated = load_study_figures(p)
    v_stated = stated.max_speed_kph * KPH_TO_MPS
    p_wheel_stated = (f0 + f1 * v_stated + f2 * v_stated**2) * v_stated
    b = c.battery
    return {
        "road_load": {"f0_n": f0, "f1_n_per_mps": f1, "f2_n_per_mps2": f2,
                      "f0_n_kph": c.road.as_kph()[0], "f1_n_per_kph": c.road.as_kph()[1],
                      "f2_n_per_kph2": c.road.as_kph()[2]},
        "power_to_mass_w_per_kg": pmr,
        "wltc_class_by_pmr": class_by_pmr(pmr),
        "base_speed_rpm": p.motor.peak_power_w / p.motor.peak_torque_nm * RAD_S_TO_RPM,
        "max_speed_rpm": p.motor.max_speed_rad_s * RAD_S_TO_RPM,
        "gears": gears,
        "stated_top_speed_kmh": stated.max_speed_kph,
        "wheel_power_for_stated_top_speed_kw": p_wheel_stated / 1000.0,
        "motor_power_for_stated_top_speed_kw": p_wheel_stated / c.eta / 1000.0,
        "inertias_kg_m2": {"wheel_each": c.inertias.wheel_each_kg_m2, "motor_side": c.inertias.motor_side_kg_m2,
                           "gearbox_output": c.inertias.gearbox_output_kg_m2, "carrier": c.inertias.carrier_kg_m2},
        "battery_model": {"e0_v": b.e0_v, "k_v_per_ah": b.k_v_per_ah, "a_v": b.a_v, "b_per_ah": b.b_per_ah,
                          "energy_from_nominal_kwh": p.battery.nominal_voltage_v * p.battery.max_capacity_ah / 1000.0},
    }


def conflicts(p: VehicleParams, fig: dict[str, Any] | None = None) -> list[str]:
    """Plain-language conflicts between the stated figures and the physics (empty = consistent)."""
    fig = fig or derived_figures(p)
    stated = load_study_figures(p)
    out = []
    need_kw = fig["motor_power_for_stated_top_speed_kw"]
    peak_kw = p.motor.peak_power_w / 1000.0
    top_loaded = max(g["top_speed_loaded_kmh"] for g in fig["gears"])
    if need_kw > peak_kw:
        out.append(
            f"stated top speed {stated.max_speed_kph:.0f} km/h needs {fig['wheel_power_for_stated_top_speed_kw']:.1f} kW "
            f"at the wheels ({need_kw:.1f} kW at the motor with driveline efficiency {build_components(p).eta:.4f}) "
            f"against the road load, but the peak power is {peak_kw:.2f} kW: the van tops out at "
            f"{top_loaded:.1f} km/h on the road; {stated.max_speed_kph:.0f} km/h is reachable only with the dyno "
            f"unloaded (motor speed limit, unloaded top speed "
            f"{max(g['top_speed_unloaded_kmh'] for g in fig['gears']):.1f} km/h)")
    pmr, cls = fig["power_to_mass_w_per_kg"], fig["wltc_class_by_pmr"]
    if cls != 3:
        out.append(
            f"power-to-mass ratio {pmr:.1f} W/kg (peak power / (mass - {p.vehicle.driver_mass_kg:g} kg)) "
            f"makes the van a WLTC class {cls} "
            f"vehicle (GTR 15 Annex 1); the study drives classes 2 and 3, and GTR 15 puts every electric vehicle "
            f"in class 3: expect trace shortfalls on WLTC 2/3")
    t_st = stated.max_torque_nm
    t_pk = p.motor.peak_torque_nm
    i1 = float(build_components(p).ratios[0])
    out.append(
        f"stated maximum torque {t_st:.2f} N m does not say which shaft: as motor torque it would put the "
        f"{peak_kw:.2f} kW peak at {p.motor.peak_power_w / t_st * RAD_S_TO_RPM:.0f} rpm (implausible for a 15 hp "
        f"4-pole machine); as wheel torque in 1st gear it means {t_st / i1:.1f} N m at the motor; the model uses "
        f"{t_pk:.1f} N m peak motor torque ({t_pk * i1 * build_components(p).eta:.0f} N m at the wheels in 1st)")
    fr = p.driveline.final_drive_ratio
    v_ul = max(g["top_speed_unloaded_kmh"] for g in fig["gears"])
    v_measured = stated.top_speed_kph_by_final_ratio.get(round(fr, 2))
    if v_measured is not None and abs(v_ul - v_measured) > 1.0:
        out.append(f"with final ratio {fr:g} the unloaded top speed is {v_ul:.1f} km/h, the study states "
                   f"{v_measured:.0f} km/h (a speed limit scales with the final ratio)")
    e_nom = fig["battery_model"]["energy_from_nominal_kwh"]
    if abs(e_nom - p.battery.rated_energy_kwh) / p.battery.rated_energy_kwh > 0.01:
        out.append(f"nominal voltage x capacity = {e_nom:.2f} kWh differs from the rated {p.battery.rated_energy_kwh:.1f} kWh")
    lo, hi = stated.motor_voltage_range_v
    bm = fig["battery_model"]
    v_oc_full = bm["e0_v"] + bm["a_v"]
    if v_oc_full < hi:
        out.append(f"the motor's stated operating range {lo:.0f}-{hi:.0f} V reaches far above the pack's open-circuit "
                   f"voltage at full charge, E0 + A = {v_oc_full:.1f} V ({p.battery.nominal_voltage_v:.0f} V nominal "
                   f"pack): only the range up to {v_oc_full:.0f} V is ever used")
    w_corner = p.motor.peak_power_w / p.motor.peak_torque_nm  # where the envelope turns from torque to power
    w_base = p.motor.loss_model.base_speed_rad_s
    if abs(w_base - w_corner) > BASE_SPEED_REL_TOL * w_corner:
        out.append(f"the loss model's base speed {w_base:g} rad/s ({w_base * RAD_S_TO_RPM:.0f} rpm) is not the "
                   f"envelope's corner, peak power / peak torque = {w_corner:.2f} rad/s "
                   f"({w_corner * RAD_S_TO_RPM:.0f} rpm): field weakening then starts elsewhere than the power limit")
    return out
