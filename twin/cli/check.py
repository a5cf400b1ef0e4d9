"""`twin check`: derived figures and data conflicts of a parameter set."""

from __future__ import annotations

import argparse
from typing import Any

from twin.cli.common import add_vehicle_options, examples, load_params_for


def cmd_check(args: argparse.Namespace) -> int:
    """Print the derived figures (road load, PMR class, motor, gears, battery model) and the conflicts."""
    from twin.lab.checks import conflicts, derived_figures
    from twin.io import to_json

    params = load_params_for(args)
    fig = derived_figures(params)
    notes = conflicts(params, fig)
    if args.json:
        print(to_json({"figures": fig, "conflicts": notes}))
        return 0
    rl = fig["road_load"]
    print(f"{params.name}: final ratio {params.driveline.final_drive_ratio:g}, mass {params.vehicle.mass_kg:g} kg")
    print(f"road load F = f0 + f1 v + f2 v^2: f0 = {rl['f0_n']:.2f} N, f1 = {rl['f1_n_per_mps']:.4f} N/(m/s), "
          f"f2 = {rl['f2_n_per_mps2']:.4f} N/(m/s)^2  (= {rl['f2_n_per_kph2']:.5f} N/(km/h)^2)")
    print(f"power-to-mass ratio {fig['power_to_mass_w_per_kg']:.2f} W/kg -> WLTC class {fig['wltc_class_by_pmr']}")
    print(f"motor: base speed {fig['base_speed_rpm']:.0f} rpm, max speed {fig['max_speed_rpm']:.0f} rpm")
    print(f"power for the stated {fig['stated_top_speed_kmh']:.0f} km/h: {fig['wheel_power_for_stated_top_speed_kw']:.2f} kW "
          f"at the wheels, {fig['motor_power_for_stated_top_speed_kw']:.2f} kW at the motor "
          f"(peak {params.motor.peak_power_w / 1000:.2f} kW)")
    print("gear  ratio    mass factor  top speed loaded [km/h]  unloaded [km/h]  max wheel force [N]")
    for g in fig["gears"]:
        print(f"{g['gear']:>4}  {g['overall_ratio']:7.3f}  {g['mass_factor']:11.4f}  {g['top_speed_loaded_kmh']:23.1f}"
              f"  {g['top_speed_unloaded_kmh']:15.1f}  {g['max_wheel_force_n']:19.0f}")
    bm = fig["battery_model"]
    print(f"battery (Tremblay): E0 = {bm['e0_v']:.3f} V, K = {bm['k_v_per_ah']:.3e} V/Ah, A = {bm['a_v']:.3f} V, "
          f"B = {bm['b_per_ah']:.5f} 1/Ah")
    for n in notes:
        print(f"conflict: {n}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `check` command."""
    p = subparsers.add_parser("check", help="derived figures and data conflicts of the parameter set",
                              epilog=examples("twin check --fr 3.54"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_check)
    return p
