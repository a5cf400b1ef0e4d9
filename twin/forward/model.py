"""The forward model: the van on the dyno (or the road) in MuJoCo, driven along the trace by a PI driver.

Each control step (default 20 Hz, `simulation.control_dt_s`):

1. read the state through `DynoSim.state_reader` (one pass over qpos/qvel: speed, distance, motor and
   wheel speeds and angles; the end of one control step is the start of the next);
2. gear logic: the strategy's gear (`twin.gears`); a change disengages the gearbox for
   `gears.shift_time_s` (no torque: the driver cannot push), then engages the new gear with an ideal
   synchroniser (the rotor's kinetic-energy change is booked in the audit);
3. the PI driver (`controllers.PIDriver`) turns the speed error at the look-ahead reference, plus a
   feed-forward from the road-load model and the reference acceleration, into a pedal in [-1, 1];
4. pedal -> torques with the same physics functions as the backward model: accelerator = fraction of
   the motor envelope at the present speed; brake = regeneration first (share and fade of
   `twin.physics.braking`, motor generating envelope, battery charge acceptance), friction for the rest;
   driveline losses as a loss torque on the gearbox output (`twin.physics.driveline`);
5. dyno absorber: road load F0 + F1 v + F2 v^2 (+ grade) on the rollers; the rollers' armature is the
   inertia simulation (`twin.forward.sim.build_model`);
6. all loads set at once (`DynoSim.apply_loads`), then `mj_step` over the physics sub-steps
   (`simulation.timestep_s`) of the physics-only model (no geoms, cameras, lights, sensors);
7. work of every applied torque over the step (torque x angle increment, exact for a zero-order hold),
   motor losses from the loss map at the mean speed, the battery integrated with the same functions as
   the backward model (`twin.physics.battery.battery_step`).

Energy audit on every run: battery (cells) = road load (absorber) + driveline + motor + battery +
friction-brake losses + change of kinetic energy - synchroniser energy; the residual is reported.
"""

from __future__ import annotations

import itertools
import math
import time as _time
from pathlib import Path
from typing import Any

import numpy as np

from controllers import PIDriver, PIDriverGains
from twin import gears as gearlib
from twin.gears import resolve_strategy
from twin.results import RunResult, cannot_follow, energy_audit, make_summary
from twin.components import build_components
from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.metrics import gtr15_drive_quality, j2951_metrics, trace_tolerance
from twin.physics import battery as batt
from twin.physics import driveline, road_load
from twin.physics.braking import regen_fade
from twin.physics.motor import torque_limit_nm
from twin.physics import vehicle
from twin.powertrain import powertrain_point
from twin.units import J_TO_WH, KPH_TO_MPS, MPS_TO_KPH


COAST_MAX_S = 3600.0
"""`coastdown` stops here if the van has not reached the end speed (a road load too small to coast on)."""


def _reference(cycle: Cycle, t: np.ndarray) -> np.ndarray:
    return np.interp(t, cycle.time_s, cycle.speed_mps, left=cycle.speed_mps[0], right=cycle.speed_mps[-1])


def run_forward(params: VehicleParams, cycle: Cycle, scene: str | Path = "scenes/dyno.xml",
                gear_strategy: str | None = None, *, record_trajectory: bool = True,
                timestep_s: float | None = None, control_dt_s: float | None = None,
                progress: bool = False, timings: dict[str, float] | None = None,
                physics_only: bool = True) -> RunResult:
    """Simulate the van forward in time along a cycle.

    Args:
        params: validated parameters.
        cycle: the speed trace to follow.
        scene: MJCF scene (dyno or road).
        gear_strategy: as for the backward model; None = the parameter file's.
        record_trajectory: keep qpos at every control step (for `twin render`).
        timestep_s, control_dt_s: override the parameter file's steps (convergence studies).
        progress: show a progress bar on stderr.
        physics_only: step the physics-only model (False: the full scene, with the same results;
            for benchmarks and the test that the two agree).
        timings: a dict to fill with where the time went [s] (benchmarks): "setup", "loop" (the
            control steps; "loop_cpu" the process CPU time of it), "mujoco" (the `mj_step` calls
            within the loop), "summary", and "n_control_steps".

    Returns:
        RunResult with one row per control step and the summary (`model: "forward"`).

    Raises:
        TwinInputError: a bad scene; SimulationError: MuJoCo reported an instability.
    """
    from twin.forward.sim import DynoSim

    overrides = {}
    if timestep_s is not None:
        overrides["timestep_s"] = timestep_s
    if control_dt_s is not None:
        overrides["control_dt_s"] = control_dt_s
    if overrides:
        from dataclasses import replace

        params = params.replace(simulation=replace(params.simulation, **overrides))
        params.simulation._check("simulation")
    t_wall = _time.perf_counter()
    c = build_components(params)
    p = params
    strategy = resolve_strategy(p, cycle, gear_strategy)
    sim = DynoSim.from_scene(scene, p, physics_only=physics_only)
    _speed_up(sim)
    sim.reset()

    dt_c = p.simulation.control_dt_s
    nsub = int(round(dt_c / sim.timestep_s))
    t0_cycle = float(cycle.time_s[0])
    n = int(math.floor((cycle.duration_s + 1e-9) / dt_c))
    t_rel = np.arange(n) * dt_c
    t_abs = t0_cycle + t_rel
    la = p.driver.lookahead_s
    v_ref = _reference(cycle, t_abs)
    v_ahead = _reference(cycle, t_abs + la)
    a_ref = (_reference(cycle, t_abs + la + 0.5 * dt_c) - _reference(cycle, t_abs + la - 0.5 * dt_c)) / dt_c
    grade = np.interp(t_abs + la, cycle.time_s, cycle.grade)
    # feed-forward without the gear-dependent rotor share (added per step)
    f_ff0 = (vehicle.tractive_force_n(p, v_ahead, a_ref, grade, total_ratio=0.0, road=c.road)
             if p.driver.feedforward else np.zeros(n))
    grade_now = np.interp(t_abs, cycle.time_s, cycle.grade)
    f_grade_now = road_load.grade_force_n(p.vehicle.mass_kg, p.environment.gravity_mps2, grade_now)

    # gear plan
    shift_time = p.gears.shift_time_s
    if isinstance(strategy, gearlib.Prescribed):
        tab = strategy.table
        planned = strategy.at(np.clip(t_abs + 0.5 * shift_time, tab.starts_s[0], tab.end_s))
    elif isinstance(strategy, gearlib.Fixed):
        planned = np.full(n, strategy.gear)
    else:
        planned = None
    shifter = gearlib.ScheduleShifter(c.schedule) if isinstance(strategy, gearlib.Schedule) else None
    optimal = (gearlib.OptimalShifter(dwell_s=p.gears.min_dwell_s, margin_w=p.gears.optimal_margin_w)
               if isinstance(strategy, gearlib.Optimal) else None)

    gains = PIDriverGains.from_params(p.driver)
    driver = PIDriver(gains)
    driver.reset()
    bstate = batt.BatteryState.from_soc(p.battery.soc_initial, c.battery)
    blim = c.battery_limits
    bpar = c.battery

    # constants for the loop
    r_w = p.vehicle.wheel_radius_m
    eta = c.eta
    j_m = c.inertias.motor_side_kg_m2
    ratios = [0.0] + [float(x) for x in c.ratios]
    gb_ratios = [0.0] + [float(x) for x in p.driveline.gear_ratios]
    road = c.road
    absorber = road_load.absorber_force_n
    mot = p.motor
    m_total_eq = float(vehicle.equivalent_mass_kg(p, ratios[1]))  # eq. 5 in 1st gear
    f_brake_max = p.braking.friction_max_decel_mps2 * p.vehicle.mass_kg
    share, brk = p.braking.regen_share, p.braking
    loss_at = c.motor_map.loss_scalar_w
    env = torque_limit_nm

    # preallocated per-step logs (plain lists: a float store is cheaper than a numpy element write;
    # turned into arrays once after the loop)
    lg_v, lg_ped, lg_wm, lg_tm, lg_lm, lg_dl, lg_fb, lg_rl, lg_bi, lg_bv, lg_bs, lg_bl, lg_bp, lg_bt, lg_fd, lg_rr, \
        lg_wl, lg_wr, lg_we = ([0.0] * n for _ in range(19))
    gear_log = [0] * n
    shifting_log = [False] * n
    full_pedal = [False] * n
    flags_log: list[tuple[bool, ...]] = [()] * n  # which battery limit bound (batt.StepFlags)
    traj = np.zeros((n + 1, sim.model.nq), dtype=np.float64) if record_trajectory else None
    traj_eq = []

    # initial gear
    target0 = int(planned[0]) if planned is not None else 1
    e_sync = sim.engage(target0, sync=True)
    ke0 = sim.kinetic_energy_j()
    gear = target0
    shift_until = -1.0
    next_gear = gear
    last_shift_t = -1e9
    dwell = p.gears.min_dwell_s

    # the named state, read once per control step (after the physics steps: the end of one control step
    # is the start of the next; a synchronised engagement changes only the rotor speed, read again then)
    read_state = sim.state_reader()
    state = read_state()
    wm_prev = state[2]
    qpos = sim.data.qpos
    step = sim.step
    apply_loads = sim.apply_loads
    bstep = batt.battery_step
    loss_torque = driveline.loss_torque_nm
    loss_idle = loss_at(0.0, 0.0)
    peak_t, peak_p, w_max = mot.peak_torque_nm, mot.peak_power_w, mot.max_speed_rad_s
    rpeak_t, rpeak_p = mot.regen_peak_torque_nm, mot.regen_peak_power_w
    taper = c.taper_rad_s
    regen_on = rpeak_t > 0
    r_w2 = r_w * r_w
    t_rel_l, v_ref_l, v_ahead_l, a_ref_l = t_rel.tolist(), v_ref.tolist(), v_ahead.tolist(), a_ref.tolist()
    f_ff0_l, f_grade_l = np.asarray(f_ff0, dtype=float).tolist(), f_grade_now.tolist()
    planned_l = planned.tolist() if planned is not None else None
    q_it = bpar.q_ah
    update = driver.update

    bar = _progress(n) if progress else None
    t_loop = _time.perf_counter()
    cpu_loop = _time.process_time()
    t_setup = t_loop - t_wall
    t_mj = 0.0
    for k in range(n):
        t = t_rel_l[k]
        v, x_m, wm, th_m, th_g, wl, wr, al, ar = state  # at the start of the step
        if traj is not None:
            traj[k] = qpos
        # ---- gears
        if shift_until >= 0.0:
            if t >= shift_until - 1e-9:
                e_sync += sim.engage(next_gear, sync=True)
                gear = next_gear
                shift_until = -1.0
                last_shift_t = t
                traj_eq.append((k, gear))
        else:
            if planned_l is not None:
                want = planned_l[k]
            elif shifter is not None:
                want = shifter.update(v)
            else:
                want = _optimal_choice(optimal, c, v, f_ff0_l[k], dt_c)
            if want != gear and (planned_l is not None or t - last_shift_t >= dwell):
                if want == 0 or gear == 0 or shift_time <= 0.0:
                    e_sync += sim.engage(want, sync=True)
                    gear = want
                    last_shift_t = t
                    traj_eq.append((k, gear))
                else:
                    sim.disengage()
                    next_gear = want
                    shift_until = t + shift_time
                    traj_eq.append((k, 0))
        engaged = shift_until < 0.0 and gear > 0
        # ---- driver
        if engaged:
            i_tot = ratios[gear]
            t_up = env(wm, peak_t, peak_p, w_max, taper)
            t_lo = env(wm, rpeak_t, rpeak_p, w_max, taper) if regen_on else 0.0
            f_drive_max = t_up * i_tot * eta / r_w
        else:
            i_tot = t_up = t_lo = f_drive_max = 0.0
        ff = f_ff0_l[k] + (j_m * i_tot * i_tot / r_w2) * a_ref_l[k]
        pedal = update(dt_c, t, v, v_ref_l[k], v_ahead_l[k], ff, f_drive_max if f_drive_max > 1e-6 else 1e-6,
                       f_brake_max)
        # ---- pedal -> torques
        refused_w = 0.0
        if pedal >= 0.0:
            t_m = pedal * t_up
            t_fric = 0.0
            full_pedal[k] = pedal >= 0.999 or (engaged and wm > w_max)
        else:
            t_w_dem = pedal * f_brake_max * r_w
            if engaged and v > 0.0:
                fade = regen_fade(v, brk)
                t_w_regen = t_w_dem * share * fade
                t_m = max(t_w_regen * eta / i_tot, -t_lo)
                # battery charge acceptance: no charging at soc_max, and within the charge limits
                p_chg_max = batt.power_limits_w(bstate.it_ah, min(bstate.i_filt_a, 0.0) - 1e-9, bpar, blim)[0]
                # (losses only make the electrical power larger: check them only if the shaft power exceeds the limit)
                if t_m * wm < -p_chg_max and t_m * wm + loss_at(wm, t_m) < -p_chg_max:
                    # scale the regenerative torque back so that the electrical power fits
                    t_m = float(c.motor_map.generating_torque_for_power_nm(
                        np.array([wm]), np.array([-p_chg_max]), np.array([t_m]))[0])
                t_w_mot = t_m * i_tot / eta
            else:
                t_m = 0.0
                t_w_mot = 0.0
            t_fric = min(0.0, t_w_dem - t_w_mot)
            # the friction brakes only stop the van, never drive it backwards
            t_fric = max(t_fric, -m_total_eq * max(v, 0.0) * r_w / dt_c)
        if not engaged:
            # gearbox in neutral: the motor matches the rotor to the speed the next gear will need (an EV's
            # active synchronisation; to rest when no gear follows), so the shift itself injects or removes
            # almost no energy: the rotor's kinetic energy goes through the motor and the battery
            if shift_until >= 0.0:
                w_target = ratios[next_gear] * 0.5 * (wl + wr)
                t_left = max(shift_until - t, dt_c)
            else:
                w_target, t_left = 0.0, max(p.gears.neutral_spin_down_s, dt_c)
            t_rev = j_m * (w_target - wm) / t_left
            lim_up = env(wm, peak_t, peak_p, w_max, taper)
            lim_lo = env(wm, rpeak_t, rpeak_p, w_max, taper) if regen_on else 0.0
            t_m = min(max(t_rev, -lim_lo), lim_up)
        # driveline loss torque on the gearbox output (opposes rotation)
        if engaged and abs(wm) > 1e-6:
            alpha = (wm - wm_prev) / dt_c
            loss_m = loss_torque(t_m - j_m * alpha, eta)
            tau_loss = -math.copysign(loss_m * gb_ratios[gear], wm)
        else:
            tau_loss = 0.0
        # absorber: road load (+ grade) at the roller surface
        f_abs = absorber(v, road, p.simulation.standstill_mps) + f_grade_l[k]
        apply_loads(t_m, tau_loss, t_fric, -f_abs)
        # ---- step
        if timings is not None:
            t_mj -= _time.perf_counter()
            step(nsub)
            t_mj += _time.perf_counter()
        else:
            step(nsub)
        state = read_state()
        _, x_1, wm_1, th_m1, th_g1, wl_1, wr_1, al_1, ar_1 = state  # at the end of the step
        d_m = th_m1 - th_m
        w_mot = t_m * d_m
        w_loss = -tau_loss * (th_g1 - th_g)
        w_brk = -0.5 * t_fric * ((al_1 - al) + (ar_1 - ar))
        w_road = f_abs * (x_1 - x_m)
        wm_avg = d_m / dt_c
        p_loss = loss_at(wm_avg, t_m) if (engaged or t_m != 0.0) else loss_idle
        p_e = w_mot / dt_c + p_loss
        i_a, v_t, e_v, loss_b, flags = bstep(bstate, p_e, dt_c, bpar, blim)
        p_acc = v_t * i_a
        if p_acc > p_e + 1e-9:  # charge refused by the battery: that energy goes to the friction brakes
            refused_w = p_acc - p_e
        wm_prev = wm
        # ---- log
        lg_v[k] = v
        lg_ped[k] = pedal
        lg_wm[k] = wm_avg
        lg_tm[k] = t_m
        lg_lm[k] = p_loss
        lg_dl[k] = w_loss / dt_c
        lg_fb[k] = w_brk / dt_c + refused_w
        lg_rl[k] = w_road / dt_c
        lg_bi[k] = i_a
        lg_bv[k] = v_t
        lg_bs[k] = 1.0 - bstate.it_ah / q_it
        lg_bl[k] = loss_b
        lg_bp[k] = e_v * i_a
        lg_bt[k] = p_acc
        lg_fd[k] = driver.force_desired_n
        lg_rr[k] = refused_w
        flags_log[k] = flags
        lg_wl[k] = wl_1
        lg_wr[k] = wr_1
        lg_we[k] = wm_1
        gear_log[k] = gear if engaged else 0
        shifting_log[k] = shift_until >= 0.0
        if bar is not None and k % 200 == 0:
            bar.update(min(200, n - k))
    t_loop = _time.perf_counter() - t_loop
    cpu_loop = _time.process_time() - cpu_loop
    if bar is not None:
        bar.close()
    if traj is not None:
        traj[n] = sim.data.qpos
    log = {k: np.array(col, dtype=float) for k, col in (
        ("speed_mps", lg_v), ("pedal", lg_ped), ("motor_speed_rad_s", lg_wm), ("motor_torque_nm", lg_tm),
        ("motor_power_mech_w", ()), ("motor_loss_w", lg_lm), ("motor_power_elec_w", ()), ("driveline_loss_w", lg_dl), ("friction_brake_loss_w", lg_fb),
        ("road_load_power_w", lg_rl), ("battery_current_a", lg_bi), ("battery_voltage_v", lg_bv),
        ("battery_soc", lg_bs), ("battery_loss_w", lg_bl), ("battery_internal_power_w", lg_bp),
        ("battery_terminal_power_w", lg_bt), ("driver_force_n", lg_fd), ("regen_refused_w", lg_rr),
        ("wheel_speed_left_rad_s", lg_wl), ("wheel_speed_right_rad_s", lg_wr), ("motor_speed_end_rad_s", lg_we))}
    gear_log = np.array(gear_log, dtype=np.int8)
    shifting_log = np.array(shifting_log, dtype=bool)
    full_pedal = np.array(full_pedal, dtype=bool)
    n_flags = len(batt.StepFlags._fields)
    battery_flags = np.fromiter(itertools.chain.from_iterable(flags_log), dtype=bool, count=n * n_flags).reshape(n, n_flags)
    ke1 = sim.kinetic_energy_j()
    # energy sums of the audit, from the per-step logs (each entry is work / dt of its step)
    sums = {"batt": float(log["battery_internal_power_w"].sum() * dt_c),
            "road": float(log["road_load_power_w"].sum() * dt_c),
            "drv": float(log["driveline_loss_w"].sum() * dt_c),
            "mot": float(log["motor_loss_w"].sum() * dt_c),
            "bat": float(log["battery_loss_w"].sum() * dt_c),
            "refused": float(log["regen_refused_w"].sum() * dt_c)}
    sums["brk"] = float(log["friction_brake_loss_w"].sum() * dt_c) - sums["refused"]
    log["motor_power_mech_w"] = log["motor_torque_nm"] * log["motor_speed_rad_s"]  # = torque x angle step / dt
    log["motor_power_elec_w"] = log["motor_power_mech_w"] + log["motor_loss_w"]
    # power through the tyres into the roller (dyno) or the road: road load + the change of kinetic
    # energy of what the rollers simulate (translating van + front wheels), per control step
    m_trans = p.vehicle.mass_kg + 2.0 * c.inertias.wheel_each_kg_m2 / (r_w * r_w)
    v_start = log["speed_mps"]
    v_end = np.append(v_start[1:], sim.vehicle_speed_mps()) if n else v_start
    log["wheel_power_w"] = log["road_load_power_w"] + 0.5 * m_trans * (v_end**2 - v_start**2) / dt_c

    series: dict[str, np.ndarray] = {"time_s": t_abs, "speed_ref_mps": v_ref}
    series.update(log)
    series["gear"] = gear_log.astype(int)
    if any(cycle.phase):  # the cycle phase of each control step (the label of the sample at or before it)
        idx = np.clip(np.searchsorted(cycle.time_s, t_abs, side="right") - 1, 0, len(cycle.phase) - 1)
        series["phase"] = np.asarray(cycle.phase, dtype=object)[idx]
    series["shifting"] = shifting_log
    series["dt_s"] = np.full(n, dt_c)
    for col, name in enumerate(batt.StepFlags._fields):
        if name != "soc_limit":
            series["battery_" + name] = battery_flags[:, col]
    series["speed_kph"] = series["speed_mps"] * MPS_TO_KPH
    summary = _summary(p, c, cycle, strategy, series, sums, ke0, ke1, e_sync, full_pedal, dt_c)
    summary["forward"].update(timestep_s=sim.timestep_s, control_dt_s=dt_c, scene=str(scene))
    summary["runtime_s"] = _time.perf_counter() - t_wall
    if timings is not None:
        timings.update(setup=t_setup, loop=t_loop, loop_cpu=cpu_loop, mujoco=t_mj, n_control_steps=n,
                       summary=summary["runtime_s"] - t_setup - t_loop)
    extras: dict[str, Any] = {}
    if traj is not None:
        extras["trajectory"] = {"time_s": np.concatenate([t_abs, [t_abs[-1] + dt_c]]) if n else t_abs,
                                "qpos": traj, "gear_events": np.array(traj_eq, dtype=np.int64).reshape(-1, 2)}
        extras["files"] = {"trajectory.npz": lambda path, tr=extras["trajectory"], s=series: _save_trajectory(path, tr, s)}
    return RunResult(series=series, summary=summary, params=p, extras=extras)


def _speed_up(sim: Any) -> None:
    """No contacts in the kinematic dyno: switch off collision and islanding (cheaper steps)."""
    import mujoco

    m = sim.model
    if m.ngeom and not np.any((m.geom_contype != 0) & (m.geom_conaffinity != 0)):
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ISLAND)


def _progress(n: int):  # noqa: ANN202
    from twin.progress import progress_bar

    return progress_bar(total=n, unit="step", desc="forward", leave=False)


def _optimal_choice(shifter: gearlib.OptimalShifter, c: Any, v: float, f_ff: float, dt_c: float) -> int:
    """Per-gear battery power for the driver's present demand (backward physics), then the shifter."""
    if v < 0.5 * KPH_TO_MPS:
        return 1
    ratios = c.ratios
    tw = np.full(ratios.shape, f_ff * c.params.vehicle.wheel_radius_m)
    pt = powertrain_point(c, np.full(ratios.shape, v), np.zeros(ratios.shape), tw, ratios)
    feasible = (pt["shortfall_torque_nm"] <= 1e-6) & ~pt["overspeed"]
    short = np.maximum(pt["shortfall_torque_nm"], 0.0) * v / c.params.vehicle.wheel_radius_m
    return int(shifter.update(pt["motor_power_elec_w"], feasible, dt_c, shortfall_w_by_gear=short))


def _save_trajectory(path: Path, traj: dict[str, np.ndarray], series: dict[str, np.ndarray]) -> None:
    from twin.io import atomic_write

    keep = {k: series[k] for k in ("time_s", "speed_ref_mps", "speed_mps", "gear", "motor_speed_rad_s",
                                   "motor_torque_nm", "battery_soc", "battery_internal_power_w")}
    if "phase" in series:
        keep["phase"] = np.asarray(series["phase"], dtype=str)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, traj_time_s=traj["time_s"], qpos=traj["qpos"].astype(np.float32),
                                gear_events=traj["gear_events"], **{f"log_{k}": v for k, v in keep.items()})

    atomic_write(path, write)


def _summary(p: VehicleParams, c: Any, cycle: Cycle, strategy: gearlib.GearStrategy, s: dict[str, np.ndarray], sums: dict[str, float],
             ke0: float, ke1: float, e_sync: float, full_pedal: np.ndarray, dt_c: float) -> dict[str, Any]:
    wh = J_TO_WH
    t = s["time_s"]
    v = s["speed_mps"]
    vr = s["speed_ref_mps"]
    dist_km = float(np.sum(v) * dt_c) / 1000.0
    e_int = s["battery_internal_power_w"] * dt_c
    e_dis, e_reg = float(e_int[e_int > 0].sum()) * wh, float(e_int[e_int < 0].sum()) * wh
    road = sums["road"]
    d_ke = ke1 - ke0
    tol = trace_tolerance(t, vr, v)
    behind = [e for e in tol["events"] if e["side"] == "low"]
    cannot, follow = cannot_follow(t, dt_c, vr - v, full_pedal)  # at full pedal and behind the trace
    s["infeasible"] = cannot  # the time series' "cannot follow" column, named as the backward model's (plots shade it)
    j = j2951_metrics(t, vr, v, c.road.f0_n, c.road.f1_n_per_mps, c.road.f2_n_per_mps2, p.vehicle.mass_kg)
    dq = gtr15_drive_quality(j)
    w_pos = np.maximum(s["wheel_power_w"], 0.0)
    w_neg = np.minimum(s["wheel_power_w"], 0.0)
    losses = {"driveline": sums["drv"] * wh, "motor": sums["mot"] * wh, "battery": sums["bat"] * wh,
              "friction_brake": (sums["brk"] + sums["refused"]) * wh}
    e_term = float((s["battery_terminal_power_w"] * dt_c).sum()) * wh
    common = {
        "model": "forward",
        "cycle": cycle.name,
        "cycle_source": cycle.source,
        "final_ratio": float(p.driveline.final_drive_ratio),
        "gear_strategy": str(strategy),
        "duration_s": float(cycle.duration_s),
        "distance_km": dist_km,
        "distance_ref_km": float(cycle.distance_m) / 1000.0,
        "energy_wheel_positive_wh": float((w_pos * dt_c).sum()) * wh,
        "energy_wheel_negative_wh": float((w_neg * dt_c).sum()) * wh,
        "energy_battery_discharge_wh": e_dis,
        "energy_battery_regen_wh": e_reg,
        "energy_battery_net_wh": sums["batt"] * wh,
        "energy_battery_terminal_net_wh": e_term,
        "consumption_wh_per_km": e_term / dist_km if dist_km > 0 else float("nan"),  # at the terminals
        "consumption_internal_wh_per_km": sums["batt"] * wh / dist_km if dist_km > 0 else float("nan"),  # cells
        "soc_start": float(p.battery.soc_initial),
        "soc_end": float(s["battery_soc"][-1]) if len(t) else float(p.battery.soc_initial),
        "losses_wh": losses,
        # battery (cells) = absorber work + the change of kinetic energy + every loss - what the ideal
        # synchroniser put in at engagements
        "audit": energy_audit(sums["batt"] * wh, e_dis, {"road_load": road * wh, "kinetic_energy_change": d_ke * wh,
                                                        **losses, "synchroniser": -e_sync * wh}),
        "trace": {
            "infeasible_s": float(follow["infeasible_s"]),
            "first_infeasible_s": float(follow["first_infeasible_s"]) if cannot.any() else None,
            "max_behind_kmh": float(follow["max_behind_kmh"]),
            "distance_deficit_m": float(cycle.distance_m - dist_km * 1000.0),
        },
    }
    own = {
        "energy_road_load_wh": road * wh,
        "kinetic_energy_change_wh": d_ke * wh,
        "synchroniser_energy_wh": e_sync * wh,
        "n_shifts": int(np.count_nonzero(np.diff(s["gear"]) != 0)),
        "trace": {
            "rmse_kmh": tol["rmse_kmh"],
            "max_error_kmh": tol["max_error_kmh"],
            "time_outside_tolerance_s": tol["time_outside_tolerance_s"],
            "n_events": tol["n_events"],
            "longest_event_s": tol["longest_event_s"],
            "valid": tol["valid"],
            "behind_events": [{"start_s": e["start_s"], "end_s": e["end_s"],
                               "max_below_band_kmh": e["max_deviation_kmh"]} for e in behind[:50]],
        },
        "drive_quality": {**{k: j[k] for k in ("ER_pct", "DR_pct", "EER_pct", "ASCR_pct", "IWR_pct", "RMSSE_kmh")},
                          "iwr_pass": dq["iwr_pass"], "rmsse_pass": dq["rmsse_pass"], "pass": dq["pass"]},
    }
    return make_summary(common, own)


def set_vehicle_speed(sim, params: VehicleParams, speed_mps: float) -> None:  # noqa: ANN001
    """Put the van (and rollers) at a speed with every coupled joint consistent, gearbox in neutral,
    rotor at rest (for coast-down tests)."""
    import mujoco

    from twin import names

    m, d = sim.model, sim.data
    r_w = params.vehicle.wheel_radius_m
    w = speed_mps / r_w

    def dof(name: str) -> int:
        return int(m.joint(name).dofadr[0])

    sim.disengage()
    d.qvel[:] = 0.0
    for j in names.DRIVEN_WHEEL_JOINTS:
        d.qvel[dof(j)] = w
    d.qvel[dof(names.DIFF_CARRIER)] = w
    d.qvel[dof(names.GEARBOX_OUTPUT)] = w * params.driveline.final_drive_ratio
    if sim.kind == "dyno":
        for j in names.ROLLER_JOINTS:
            d.qvel[dof(j)] = speed_mps / sim.roller_radius_m
    else:
        d.qvel[dof(names.CHASSIS_X)] = speed_mps
        for j in (names.WHEEL_FL_SPIN, names.WHEEL_FR_SPIN):
            d.qvel[dof(j)] = w
    mujoco.mj_forward(m, d)


def coastdown(params: VehicleParams, scene: str | Path = "scenes/dyno.xml", v0_kph: float = 100.0,
              v1_kph: float = 20.0, *, road: road_load.RoadLoadCoefficients | None = None,
              wheel_drag: road_load.RoadLoadCoefficients | None = None) -> dict[str, Any]:
    """Coast down with the motor disconnected: the absorber alone decelerates the van.

    Args:
        params: the van.
        scene: a dyno or road scene.
        v0_kph, v1_kph: start and end speed of the coast.
        road: what the absorber applies (default: the parameters' road load), held over each control step.
        wheel_drag: an extra drag of the same form on the driven wheels (a loss of the van that the scene
            lacks; `twin.dyno_setting`), held over each control step; None: none.

    Returns the simulated time from v0 to v1 (linear interpolation between control steps), the
    equivalent mass the coasting van has in neutral, and the speed trace.
    """
    from twin.forward.sim import DynoSim

    rl = build_components(params).road if road is None else road
    sim = DynoSim.from_scene(scene, params)
    _speed_up(sim)
    sim.reset()
    set_vehicle_speed(sim, params, v0_kph * KPH_TO_MPS)
    dt_c = params.simulation.control_dt_s
    nsub = int(round(dt_c / sim.timestep_s))
    v1 = v1_kph * KPH_TO_MPS
    v_still = params.simulation.standstill_mps
    r_w = params.vehicle.wheel_radius_m
    absorber = road_load.absorber_force_n
    t, v = [0.0], [sim.vehicle_speed_mps()]
    while v[-1] > v1 and t[-1] < COAST_MAX_S:
        sim.set_absorber_force_n(-absorber(v[-1], rl, v_still))
        if wheel_drag is not None:
            sim.set_wheel_brake_torque_nm(-absorber(v[-1], wheel_drag, v_still) * r_w)
        sim.step(nsub)
        t.append(t[-1] + dt_c)
        v.append(sim.vehicle_speed_mps())
    tt, vv = np.array(t), np.array(v)
    k = len(tt) - 1
    t_hit = tt[k - 1] + (vv[k - 1] - v1) / (vv[k - 1] - vv[k]) * dt_c if k >= 1 else 0.0
    m_eq = vehicle.neutral_equivalent_mass_kg(params)
    return {"time_to_v1_s": float(t_hit), "m_eq_neutral_kg": float(m_eq), "time_s": tt, "speed_mps": vv}
