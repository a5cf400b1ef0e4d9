"""The backward (quasi-static) model: the speed trace is imposed, the powertrain is solved backwards.

Pipeline, vectorised over the whole cycle (and over several final ratios at once for sweeps):

    speed trace -> acceleration -> forces -> wheel torque and speed -> gear -> motor operating point
    -> feasibility against the motor envelope -> motor losses -> battery power, current, SOC

Discretisation (stated once, used everywhere): the cycle's samples t_0..t_N bound N intervals. On
interval k the speed is the mean v_k = (v(t_k) + v(t_k+1))/2 and the acceleration the forward
difference a_k = (v(t_k+1) - v(t_k))/(t_k+1 - t_k), both constant over the interval (the GTR 15
Annex 7 convention); the distance is then exactly the trapezoidal distance of the trace. Each row of
the time series is one interval, labelled with its start time.

Inertia: the paper's mass factor (eq. 5) is split into its wheel part, applied at the wheels, and its
motor part, applied at the motor shaft ahead of the gearbox (`twin.physics.vehicle`), which is where
the forward MuJoCo model has it too.

The model does not pretend: where the trace asks for more than the motor can give in the chosen
gear, the motor torque is capped at its envelope, the shortfall is recorded and the energy is that of
the capped torque; the summary counts those seconds and warns.
"""

from __future__ import annotations

import math
import time as _time
from typing import Any

import numpy as np

from twin import gears as gearlib
from twin.backward.battery_solver import simulate_power_profile
from twin.gears import resolve_strategy
from twin.components import Components, build_components
from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.errors import TwinInputError
from twin.physics import braking, driveline, road_load, vehicle
from twin.powertrain import (SHORTFALL_TOL_NM, powertrain_point, rotor_sync_fraction, wheel_force_demand_n,
                             with_motor_torque)
from twin.results import RunResult, cannot_follow, energy_audit, make_summary
from twin.backward.arrays import Picked, intervals, rows_view
from twin.backward.gear_choice import select_gears
from twin.backward.trace_repair import _repair_speeds
from twin.units import J_TO_WH, MPS_TO_KPH

def cycle_intervals(cycle: Cycle) -> dict[str, np.ndarray]:
    """Interval quantities of a trace: start time, step, mean speed, acceleration, mean grade."""
    t = np.asarray(cycle.time_s, dtype=float)
    v = np.asarray(cycle.speed_mps, dtype=float)
    g = np.asarray(cycle.grade, dtype=float)
    dt = np.diff(t)
    return {
        "time_s": t[:-1],
        "dt_s": dt,
        "speed_mps": 0.5 * (v[:-1] + v[1:]),
        "accel_mps2": np.diff(v) / dt,
        "grade": 0.5 * (g[:-1] + g[1:]),
    }


def _rotor_speeds(speeds_mps: np.ndarray, ratio: np.ndarray, r_m: float, dt_s: np.ndarray,
                  shift_time_s: float = 0.0, spin_down_s: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotor speed at the start and end of each interval: the end in the interval's gear, the start where the
    previous interval ended, so the motor makes up the jump of a gear change itself.

    In neutral (ratio 0) the rotor follows the motor controller's law of the forward model (both models
    must turn it the same way, or a shift books different energies in each):

    * a run of neutral intervals that ends in a gear within `shift_time_s` is a shift's torque gap: the
      motor brings the rotor from where it was to the next gear's speed at the end of the gap, at a steady
      rate (active synchronisation), so the engagement needs no jump;
    * any other neutral run: the motor brakes the rotor with -J w / `spin_down_s` (`gears.neutral_spin_down_s`), held over
      each interval, i.e. w_end = w_start max(0, 1 - dt / spin_down_s) (at rest after one 1-s
      interval).

    Both are `twin.powertrain.rotor_sync_fraction`, the law the forward model's motor follows, applied
    interval after interval.

    (Stopping the rotor in every neutral interval instead would, at a 50-ms step, spin it down and up
    again within one step each across a 0.5-s shift, beyond the motor's envelope.)
    """
    ratio = rows_view(ratio, speeds_mps.shape[:-1] + (speeds_mps.shape[-1] - 1,))
    w_end = speeds_mps[..., 1:] / r_m * ratio
    neutral = ratio <= 0.0
    n = neutral.shape[-1]
    dt = np.asarray(dt_s, dtype=float)
    spin_s = spin_down_s
    # with intervals of at least spin_down_s and longer than a shift (the 1-s cycles) neither law
    # differs from "at rest at the end of a neutral interval": skip the search for neutral runs
    if n and neutral.any() and float(dt.min()) < max(spin_s, shift_time_s + 1e-9):
        w_end = np.array(w_end, dtype=float)
        w_end2 = w_end.reshape(-1, n)  # a view: rows of (k, N), or the one row of (N,)
        neutral2 = neutral.reshape(-1, n)
        speeds2 = np.asarray(speeds_mps).reshape(-1, n + 1)
        ratio2 = ratio.reshape(-1, n)
        tt = np.concatenate([[0.0], np.cumsum(dt)]) if dt.ndim else np.arange(n + 1) * float(dt)
        dt_n = np.diff(tt)
        for row in range(neutral2.shape[0]):
            edges = np.diff(np.concatenate([[0], neutral2[row].astype(np.int8), [0]]))
            for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # neutral on [a, b)
                w0 = float(w_end2[row, a - 1]) if a > 0 else 0.0  # where the last gear left the rotor
                if b < n and tt[b] - tt[a] <= shift_time_s + 1e-9:  # a shift's gap: the next gear's speed at its end
                    w1, left = speeds2[row, b] / r_m * ratio2[row, b], tt[b] - tt[a:b]
                elif w0 != 0.0:  # no gear to come: to rest
                    w1, left = 0.0, spin_s
                else:
                    continue
                # the synchroniser's law step after step: each interval closes the fraction f of the gap
                # to the target, so the gap left is the product of (1 - f)
                w_end2[row, a:b] = w1 + (w0 - w1) * np.cumprod(1.0 - rotor_sync_fraction(dt_n[a:b], left))
    w_start = np.concatenate([speeds_mps[..., :1] / r_m * ratio[..., :1], w_end[..., :-1]], axis=-1)
    return w_start, w_end, dt_s


def _patch(c: Components, pt: dict[str, np.ndarray], mask: np.ndarray, v: np.ndarray, a: np.ndarray,
           t_w: np.ndarray, ratio: np.ndarray, regen_ok: np.ndarray, rotor: tuple) -> None:
    """Solve the operating points again where `mask` (k, N) is set, in place in `pt`."""
    pick = Picked(mask)
    w_s, w_e, dt_s = (pick.get(x) for x in rotor)
    sub = powertrain_point(c, *(pick.get(x) for x in (v, a, t_w, ratio, regen_ok)), rotor=(w_s, w_e, dt_s))
    for key, val in sub.items():
        pick.put(pt[key], val)


def _regen_share_accepted(c: Components, pick: Picked, t_new: np.ndarray, t_in: np.ndarray, v: np.ndarray,
                          t_w: np.ndarray, ratio: np.ndarray, regen_ok: np.ndarray) -> np.ndarray:
    """`regen_ok` with, at the `pick`ed elements, the share of the regenerative braking target that the
    motor torque `t_new` (t_in the rotor's inertia torque) carries: the record of how far regeneration was
    cut back."""
    full = driveline.input_torque_from_wheel_nm(
        braking.regen_target_wheel_torque_nm(pick.get(t_w), pick.get(v), c.params.braking), pick.get(ratio), c.eta)
    share = np.divide(t_new - t_in, full, out=np.zeros_like(full), where=full < 0.0)  # gearbox torque at share 1
    out = np.array(regen_ok, dtype=float)
    pick.put(out, np.minimum(np.maximum(share, 0.0), pick.get(regen_ok)))
    return out


def _evaluate(c: Components, cycle: Cycle, strategy: gearlib.GearStrategy, fr_scale: np.ndarray, repair: bool = True,
              gears: np.ndarray | None = None, regen_scale: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Whole backward pipeline on arrays of shape (k, N): k final ratios x N intervals.

    1. the reference trace: demand, gears, operating points, and where the van cannot follow it;
    2. (repair) rows that cannot follow get the trace they actually drive (`_repair_speeds`), and the
       operating points are solved again where the trace or the gear changed;
    3. the battery on the driven trace; where it takes less charge than offered (at its charge-current,
       voltage or SOC limit), the regeneration is cut back to exactly what it takes (the friction brakes
       brake the rest) and those intervals are solved again; the battery's solution stands.
    """
    p = c.params
    k_rows = fr_scale.shape[0]
    r = p.vehicle.wheel_radius_m
    t = np.asarray(cycle.time_s, dtype=float)
    iv = cycle_intervals(cycle)
    dt, v_ref, a_ref = iv["dt_s"], iv["speed_mps"], iv["accel_mps2"]
    time_s = iv["time_s"]
    shape = (k_rows, v_ref.size)
    ratio_of_gear = np.concatenate([[0.0], c.ratios])

    f_ref = wheel_force_demand_n(c, v_ref, a_ref, iv["grade"])
    t_ref = rows_view(f_ref * r, shape)
    if gears is not None:  # a given gear per interval (e.g. the gears a forward run used)
        gear = rows_view(np.asarray(gears, dtype=int), shape)
    else:
        gear = select_gears(c, strategy, time_s, dt, v_ref, a_ref, t_ref, fr_scale)
    ratio = ratio_ref = ratio_of_gear[gear] * fr_scale
    regen_ok = np.ones(shape) if regen_scale is None else np.array(rows_view(regen_scale, shape), dtype=float)
    speeds = rows_view(np.asarray(cycle.speed_mps, dtype=float), (k_rows, t.size))
    rotor = _rotor_speeds(speeds, ratio, r, dt, p.gears.shift_time_s, p.gears.neutral_spin_down_s)
    pt = powertrain_point(c, v_ref, a_ref, t_ref, ratio, regen_allowed=regen_ok, rotor=rotor)
    pt = {key: val if val.shape == shape and val.flags.writeable and val.base is None
          else np.array(rows_view(val, shape)) for key, val in pt.items()}  # own (k, N) arrays, to patch
    short_ref = pt["shortfall_torque_nm"].copy()
    over_ref = pt["overspeed"] & (v_ref > 0)
    infeasible_ref = (short_ref > SHORTFALL_TOL_NM) | over_ref

    v, a, t_w = rows_view(v_ref, shape), rows_view(a_ref, shape), t_ref
    if repair and gears is None and infeasible_ref.any():
        bad_rows = np.flatnonzero(infeasible_ref.any(axis=1))
        f_grade = road_load.grade_force_n(p.vehicle.mass_kg, p.environment.gravity_mps2, iv["grade"])
        driven = np.array(speeds)
        driven[bad_rows] = _repair_speeds(c, strategy, t, speeds[0], f_grade, infeasible_ref[bad_rows],
                                          fr_scale[bad_rows, 0])
        moved = driven != speeds  # samples off the reference
        if moved.any():
            speeds = driven
            _, v, a = intervals(t, speeds)
            t_w = wheel_force_demand_n(c, v, a, iv["grade"]) * r
            gear_ref = gear
            same_iv = ~(moved[:, :-1] | moved[:, 1:])
            gear = select_gears(c, strategy, time_s, dt, v, a, t_w, fr_scale, previous=(gear_ref, same_iv))
            ratio = ratio_of_gear[gear] * fr_scale
            rotor = _rotor_speeds(speeds, ratio, r, dt, p.gears.shift_time_s, p.gears.neutral_spin_down_s)
            # an interval changes with its own speeds or gear, and with the previous gear (its rotor start)
            shifted = gear != gear_ref
            redo = ~same_iv | shifted
            redo[:, 1:] |= shifted[:, :-1]
            _patch(c, pt, redo, v, a, t_w, ratio, regen_ok, rotor)

    b = p.battery
    dt_b = float(dt[0]) if dt.size and np.all(dt == dt[0]) else dt  # a uniform step as a scalar: the faster path
    bt = simulate_power_profile(pt["motor_power_elec_w"], dt_b, c.battery, c.battery_limits, b.soc_initial)
    frac = bt["charge_accepted_fraction"]
    limited = (frac < 1.0) & (pt["motor_power_elec_w"] < 0.0) & (regen_ok > 0.0) & (ratio > 0.0)
    if limited.any():
        # where the battery takes less charge than offered (its current, voltage or SOC limit), the
        # regeneration is cut back to what it takes and the friction brakes brake the rest: the motor
        # torque that gives exactly that electrical power (the inverse of the loss map), and the rest of
        # the operating point from it; `regen_allowed` records the share of the regenerative target it
        # carries. The battery's solution stands: with the power it accepted, its currents are the same.
        pick = Picked(limited)
        p_acc = pick.get(pt["motor_power_elec_w"]) * pick.get(frac)
        t_m_old = pick.get(pt["motor_torque_nm"])
        w_mot = pick.get(pt["motor_speed_rad_s"])
        t_new = c.motor_map.generating_torque_for_power_nm(w_mot, p_acc, t_m_old)
        t_in = t_m_old - pick.get(pt["gearbox_input_torque_nm"])  # t_gb = t_m - t_in (geared)
        regen_ok = _regen_share_accepted(c, pick, t_new, t_in, v, t_w, ratio, regen_ok)
        sub = with_motor_torque(c, pick.get(v), pick.get(t_w), pick.get(ratio),
                                pick.get(pt["gearbox_input_speed_rad_s"]), w_mot, t_in, t_new)
        sub["motor_torque_demand_nm"] = t_new
        for key, val in sub.items():
            pick.put(pt[key], val)
    pt["speed_mps"] = v
    pt["accel_mps2"] = a
    pt["speed_samples_mps"] = speeds
    pt["gear"] = gear
    pt["ratio"] = ratio
    pt["wheel_torque_demand_nm"] = t_w
    pt["wheel_power_demand_w"] = rows_view(f_ref * v_ref, shape)  # the same on every row
    pt["reference_shortfall_torque_nm"] = short_ref
    pt["reference_overspeed"] = over_ref
    pt["reference_infeasible"] = infeasible_ref
    pt["caught_up"] = bool(repair and gears is None)  # short rows drive the full-power catch-up
    pt["reference_ratio"] = ratio_ref
    pt["intervals"] = iv  # the reference intervals, for the summaries and the time series
    pt["regen_allowed"] = regen_ok
    for key in ("current_a", "voltage_v", "soc", "loss_w", "internal_power_w", "terminal_power_w", "feasible",
                "over_current", "under_voltage", "over_voltage"):
        pt["battery_" + key] = bt[key]
    # `battery_soc` is the state at the start of each interval; the summary's soc_end is the state after
    # the last one (the battery solver's final state; its solution stands, see above)
    pt["battery_soc_after_last_interval"] = bt["soc_final"]
    return pt


def _summaries(c: Components, cycle: Cycle, pt: dict[str, np.ndarray], strategy: gearlib.GearStrategy | str,
               fr: np.ndarray) -> list[dict[str, Any]]:
    """Summary dict per final ratio (row of the (k, N) arrays)."""
    p = c.params
    iv = pt["intervals"]
    dt = iv["dt_s"]
    v_ref = iv["speed_mps"]
    v = pt["speed_mps"]
    r = p.vehicle.wheel_radius_m
    wh = lambda x: (x @ dt) * J_TO_WH  # noqa: E731 - local integral helper (one BLAS pass)

    short_nm = np.maximum(pt["reference_shortfall_torque_nm"], 0.0)
    short_w = short_nm * v_ref / r
    m_eq = vehicle.equivalent_mass_kg(p, pt["reference_ratio"])
    decel_deficit_kph_per_s = short_nm / r / m_eq * MPS_TO_KPH
    batt_lim = ~pt["battery_feasible"] | pt["battery_over_current"] | pt["battery_under_voltage"] | pt["battery_over_voltage"]
    deficit_mps = np.asarray(cycle.speed_mps)[None, :] - pt["speed_samples_mps"]
    off_trace = (deficit_mps[:, 1:] > 1e-6) | (deficit_mps[:, :-1] > 1e-6)
    # off the trace the van drives at full power: it cannot follow where it is behind; told to drive the trace
    # as given (no catch-up), it cannot follow where it is short of what the trace asks
    infeasible, follow = cannot_follow(iv["time_s"], dt, np.maximum(deficit_mps[:, 1:], deficit_mps[:, :-1]), off_trace,
                                       mask=None if pt["caught_up"] else rows_view(pt["reference_infeasible"],
                                                                                   (fr.size, dt.size)))
    pt["cannot_follow"] = infeasible

    e_int = pt["battery_internal_power_w"]
    terms = {
        "wheel": wh(pt["wheel_power_w"]),
        "motor_side_inertia": wh(pt["motor_side_inertia_power_w"]),
        "driveline": wh(pt["driveline_loss_w"]),
        "motor": wh(pt["motor_loss_w"]),
        "battery": wh(pt["battery_loss_w"]),
        "friction_brake": wh(pt["friction_brake_loss_w"]),
    }
    dist_km = (v @ dt) / 1000.0
    dist_ref_km = float(v_ref @ dt) / 1000.0
    still_short = (pt["shortfall_torque_nm"] > SHORTFALL_TOL_NM * 1e3) | (pt["overspeed"] & (v > 0))
    if dt.size and np.all(dt == dt[0]):  # seconds flagged: a count on a uniform step
        secs = lambda mask: np.count_nonzero(rows_view(mask, e_int.shape), axis=-1) * float(dt[0])  # noqa: E731
    else:
        secs = lambda mask: rows_view(mask, e_int.shape).astype(float) @ dt  # noqa: E731
    e_dis = wh(np.maximum(e_int, 0.0))
    w_pos = wh(np.maximum(pt["wheel_power_w"], 0.0))
    demand = pt["wheel_power_demand_w"]  # the reference's, the same on every row
    # every per-row figure as one array over the rows, then plain floats for the dicts
    rows = {
        "e_dis": e_dis, "e_reg": wh(e_int) - e_dis,
        "w_pos": w_pos, "w_neg": terms["wheel"] - w_pos,
        "d_pos": wh(np.maximum(demand[..., :1, :] if demand.ndim == 2 else demand, 0.0)),
        "term": wh(pt["battery_terminal_power_w"]),
        "d_km": dist_km, "inf_s": follow["infeasible_s"], "over_s": secs(pt["reference_overspeed"]),
        "off_s": secs(off_trace), "still_s": secs(still_short), "lim_s": secs(batt_lim),
        "short_kw": short_w.max(axis=-1, initial=0.0) / 1000.0,
        "short_kmh_s": decel_deficit_kph_per_s.max(axis=-1, initial=0.0),
        "behind_kmh": follow["max_behind_kmh"],
        "soc_end": np.broadcast_to(pt["battery_soc_after_last_interval"], (fr.size,)),  # after the last interval
        "first": follow["first_infeasible_s"],
    }
    rows.update({"t_" + name: val for name, val in terms.items()})
    table = np.empty((len(rows), fr.size))  # one block, one conversion to floats
    for n_row, val in enumerate(rows.values()):
        table[n_row] = val
    rows = dict(zip(rows, table.tolist()))
    out = []
    for k in range(fr.size):
        row = {name: val[k] for name, val in rows.items()}
        e_dis, e_net, d_km = row["e_dis"], row["e_dis"] + row["e_reg"], row["d_km"]
        common = {
            "model": "backward",
            "cycle": cycle.name,
            "cycle_source": cycle.source,
            "final_ratio": float(fr[k]),
            "gear_strategy": str(strategy),
            "duration_s": float(cycle.duration_s),
            "distance_km": d_km,
            "distance_ref_km": dist_ref_km,
            "energy_wheel_positive_wh": row["w_pos"],
            "energy_wheel_negative_wh": row["w_neg"],
            "energy_battery_discharge_wh": e_dis,
            "energy_battery_regen_wh": row["e_reg"],
            "energy_battery_net_wh": e_net,
            "energy_battery_terminal_net_wh": row["term"],
            "consumption_wh_per_km": row["term"] / d_km if d_km > 0 else float("nan"),  # at the terminals
            "consumption_internal_wh_per_km": e_net / d_km if d_km > 0 else float("nan"),  # the cells
            "soc_start": float(p.battery.soc_initial),
            "soc_end": row["soc_end"],
            "losses_wh": {name: row["t_" + name] for name in ("driveline", "motor", "battery", "friction_brake")},
            # battery (cells) = wheel work + the motor-speed parts' inertia + every loss
            "audit": energy_audit(e_net, e_dis, {name: row["t_" + name] for name in terms}),
            "trace": {
                "infeasible_s": row["inf_s"],
                "first_infeasible_s": None if math.isnan(row["first"]) else row["first"],
                "max_behind_kmh": row["behind_kmh"],
                "distance_deficit_m": (dist_ref_km - d_km) * 1000.0,
            },
        }
        own = {
            "energy_wheel_demand_positive_wh": row["d_pos"],
            "motor_side_inertia_wh": row["t_motor_side_inertia"],
            "trace": {
                "max_shortfall_kw": row["short_kw"],
                "max_shortfall_kmh_per_s": row["short_kmh_s"],
                "overspeed_s": row["over_s"],
                "off_trace_s": row["off_s"],
                "residual_shortfall_s": row["still_s"],
                "battery_limit_s": row["lim_s"],
            },
        }
        out.append(make_summary(common, own))
    return out


def run_backward(params: VehicleParams, cycle: Cycle, gear_strategy: str | gearlib.GearStrategy | None = None,
                 repair: bool = True, gears: np.ndarray | None = None,
                 regen_scale: np.ndarray | None = None) -> RunResult:
    """Run the backward model on one cycle.

    Args:
        params: validated parameters (final ratio included).
        cycle: the speed trace.
        gear_strategy: 'auto', 'nedc', 'schedule', 'optimal' or 'fixed:N', or a parsed strategy (`twin.gears`);
            None = the parameter file's.
        repair: where the van cannot follow the trace, drive it at full power until it is back on it
            (default); False keeps the reference trace and caps the motor torque (the energy is then
            that of a van that does not exist, kept for comparison).
        gears: optional gear per interval (0 = disconnected) instead of the strategy's choice
            (`twin compare` replays the forward run's gears); no repair then.
        regen_scale: optional factor (0..1) per interval on the regenerative share of braking
            (`twin compare` replays the forward run's brake blending).

    Returns:
        RunResult with one row per cycle interval and the summary.
    """
    t0 = _time.perf_counter()
    c = build_components(params)
    strategy = resolve_strategy(params, cycle, gear_strategy)
    fr = np.array([params.driveline.final_drive_ratio])
    if gears is not None and len(gears) != len(cycle.time_s) - 1:
        raise TwinInputError(f"gears: need one gear per interval ({len(cycle.time_s) - 1}), got {len(gears)}")
    pt = _evaluate(c, cycle, strategy, np.ones((1, 1)), repair=repair, gears=gears, regen_scale=regen_scale)
    summary = _summaries(c, cycle, pt, "given" if gears is not None else strategy, fr)[0]
    iv = pt["intervals"]
    series = {"time_s": iv["time_s"], "dt_s": iv["dt_s"], "speed_ref_mps": iv["speed_mps"], "grade": iv["grade"]}
    for k, arr in pt.items():
        if isinstance(arr, np.ndarray) and arr.ndim == 2 and arr.shape[-1] == iv["dt_s"].size:
            series[k] = np.ascontiguousarray(arr[0])
    series["speed_kph"] = series["speed_mps"] * MPS_TO_KPH
    series["infeasible"] = series.pop("cannot_follow")  # the summary's "cannot follow" (plots shade it)
    summary["runtime_s"] = _time.perf_counter() - t0
    return RunResult(series=series, summary=summary, params=params)


SWEEP_BLOCK_SAMPLES = 27_000
"""Rows x intervals that `sweep_backward` evaluates at once (15 final ratios of a WLTC), so that the
working arrays stay in the CPU cache; the block sizes measured are in docs/PERFORMANCE.md."""


def sweep_backward(params: VehicleParams, cycle: Cycle, final_ratios: np.ndarray,
                   gear_strategy: str | gearlib.GearStrategy | None = None, repair: bool = True) -> list[dict[str, Any]]:
    """Backward summaries for many final ratios at once, vectorised across the ratios."""
    fr = np.asarray(final_ratios, dtype=float).ravel()
    if fr.size == 0 or not np.all(np.isfinite(fr)) or np.any(fr <= 0):
        raise TwinInputError("final ratios must be finite numbers > 0")
    c = build_components(params)
    strategy = resolve_strategy(params, cycle, gear_strategy)
    scale = (fr / params.driveline.final_drive_ratio)[:, None]
    # rows in blocks whose (rows x intervals) arrays stay in the CPU cache (each row is independent)
    step = max(1, SWEEP_BLOCK_SAMPLES // max(1, len(cycle.time_s) - 1))
    out: list[dict[str, Any]] = []
    for lo in range(0, fr.size, step):
        pt = _evaluate(c, cycle, strategy, scale[lo:lo + step], repair=repair)
        out += _summaries(c, cycle, pt, strategy, fr[lo:lo + step])
    return out
