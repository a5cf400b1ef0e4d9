"""The forward model: the van on the dyno (or the road) in MuJoCo, driven along the trace by a PI driver.

Each control step (default 20 Hz, `simulation.control_dt_s`) of the loop (`_drive`):

1. read the state through `DynoSim.state_reader` (one pass over qpos/qvel: speed, distance, motor and
   wheel speeds and angles; the end of one control step is the start of the next);
2. gear step: the strategy's own per-step choice (`GearStrategy.shifter`, `twin.gears`); a change
   disengages the gearbox for `gears.shift_time_s` (no torque: the driver cannot push), then engages the
   new gear with an ideal synchroniser (the rotor's kinetic-energy change is booked in the audit);
3. the PI driver (`controllers.PIDriver`) turns the speed error at the look-ahead reference, plus a
   feed-forward from the road-load model and the reference acceleration, into a pedal in [-1, 1];
4. command: pedal -> motor, friction and loss torques by `twin.powertrain.step_command` (accelerator =
   fraction of the motor envelope; brake = regeneration first, within the generating envelope and the
   battery's charge acceptance, friction for the rest; the driveline loss torque on the gearbox output),
   and in neutral the rotor synchroniser (`twin.powertrain.rotor_sync_fraction`, the backward model's law too);
5. dyno absorber: road load F0 + F1 v + F2 v^2 (+ grade) on the rollers; the rollers' armature is the
   inertia simulation (`twin.forward.sim.build_model`);
6. all loads set at once (`DynoSim.apply_loads`), then `mj_step` over the physics sub-steps
   (`simulation.timestep_s`) of the physics-only model (no geoms, cameras, lights, sensors);
7. log: the work of every applied torque over the step (torque x angle increment, exact for a zero-order
   hold), motor losses from the loss map at the mean speed, the battery integrated with the same
   functions as the backward model (`twin.physics.battery.battery_step`); one row of `STEP_LOG` per step.

Energy audit on every run: battery (cells) = road load (absorber) + driveline + motor + battery +
friction-brake losses + change of kinetic energy - synchroniser energy; the residual is reported.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from controllers import PIDriver, PIDriverGains
from twin import gears as gearlib
from twin.gears import resolve_strategy
from twin.io import save_trajectory
from twin.results import RunResult, cannot_follow, energy_audit, make_summary
from twin.components import build_components
from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.lab.metrics import gtr15_drive_quality, j2951_metrics, trace_tolerance
from twin.physics import battery as batt
from twin.physics import driveline, road_load
from twin.physics.motor import torque_limit_nm
from twin.physics import vehicle
from twin.powertrain import SHORTFALL_TOL_NM, powertrain_point, rotor_sync_fraction, step_command, step_constants
from twin.units import J_TO_WH, KPH_TO_MPS, MPS_TO_KPH


COAST_MAX_S = 3600.0
"""`coastdown` stops here if the van has not reached the end speed (a road load too small to coast on)."""


def _reference(cycle: Cycle, t: np.ndarray) -> np.ndarray:
    return np.interp(t, cycle.time_s, cycle.speed_mps, left=cycle.speed_mps[0], right=cycle.speed_mps[-1])


def run_forward(params: VehicleParams, cycle: Cycle, scene: str | Path = "scenes/dyno.xml",
                gear_strategy: str | gearlib.GearStrategy | None = None, *, record_trajectory: bool = True,
                timestep_s: float | None = None, control_dt_s: float | None = None,
                progress: bool = False, timings: dict[str, float] | None = None,
                physics_only: bool = True) -> RunResult:
    """Simulate the van forward in time along a cycle.

    Args:
        params: validated parameters.
        cycle: the speed trace to follow.
        scene: MJCF scene (dyno or road).
        gear_strategy: as for the backward model (text or a parsed `twin.gears` strategy); None = the
            parameter file's.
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

    t_wall = _time.perf_counter()
    p = _with_steps(params, timestep_s, control_dt_s)
    c = build_components(p)
    strategy = resolve_strategy(p, cycle, gear_strategy)
    sim = DynoSim.from_scene(scene, p, physics_only=physics_only)
    _speed_up(sim)
    sim.reset()
    plan = _Plan(p, c, cycle, strategy, sim)
    clock = {"setup": _time.perf_counter() - t_wall}
    run = _drive(plan, sim, record_trajectory, _progress(plan.n) if progress else None, clock)
    series, sums = _series(plan, cycle, run.log, sim)
    summary = _summary(p, c, cycle, strategy, series, sums, run.ke0, sim.kinetic_energy_j(), run.e_sync[0],
                       series.pop("full_pedal"), plan.dt_s)
    summary["forward"].update(timestep_s=sim.timestep_s, control_dt_s=plan.dt_s, scene=str(scene))
    summary["runtime_s"] = _time.perf_counter() - t_wall
    if timings is not None:
        timings.update(clock, n_control_steps=plan.n, summary=summary["runtime_s"] - clock["setup"] - clock["loop"])
    extras: dict[str, Any] = {}
    if run.traj is not None:
        t_abs, dt_c = plan.t_abs, plan.dt_s
        extras["trajectory"] = {"time_s": np.concatenate([t_abs, [t_abs[-1] + dt_c]]) if plan.n else t_abs,
                                "qpos": run.traj, "gear_events": np.array(run.events, dtype=np.int64).reshape(-1, 2)}
        extras["files"] = {"trajectory.npz": lambda path, tr=extras["trajectory"], s=series: save_trajectory(path, tr, s)}
    return RunResult(series=series, summary=summary, params=p, extras=extras)


def _with_steps(params: VehicleParams, timestep_s: float | None, control_dt_s: float | None) -> VehicleParams:
    """The parameters with the physics and control steps overridden (convergence studies)."""
    overrides = {k: v for k, v in (("timestep_s", timestep_s), ("control_dt_s", control_dt_s)) if v is not None}
    if not overrides:
        return params
    from dataclasses import replace

    params = params.replace(simulation=replace(params.simulation, **overrides))
    params.simulation._check("simulation")
    return params


class _Plan:
    """What a forward run knows before its first step: the control-step grid, the reference and its
    look-ahead, the driver's feed-forward, the van's constants and the step functions."""

    def __init__(self, p: VehicleParams, c: Any, cycle: Cycle, strategy: gearlib.GearStrategy, sim: Any) -> None:
        self.p, self.c, self.strategy = p, c, strategy
        self.dt_s = dt_c = p.simulation.control_dt_s
        self.nsub = int(round(dt_c / sim.timestep_s))
        self.n = n = int(math.floor((cycle.duration_s + 1e-9) / dt_c))
        self.t_rel = np.arange(n) * dt_c
        self.t_abs = t_abs = float(cycle.time_s[0]) + self.t_rel
        la = p.driver.lookahead_s
        self.v_ref = _reference(cycle, t_abs)
        self.v_ahead = _reference(cycle, t_abs + la)
        self.a_ref = (_reference(cycle, t_abs + la + 0.5 * dt_c) - _reference(cycle, t_abs + la - 0.5 * dt_c)) / dt_c
        grade = np.interp(t_abs + la, cycle.time_s, cycle.grade)
        # feed-forward without the gear-dependent rotor share (added per step)
        self.f_ff0 = (vehicle.tractive_force_n(p, self.v_ahead, self.a_ref, grade, total_ratio=0.0, road=c.road)
                      if p.driver.feedforward else np.zeros(n))
        grade_now = np.interp(t_abs, cycle.time_s, cycle.grade)
        self.f_grade = road_load.grade_force_n(p.vehicle.mass_kg, p.environment.gravity_mps2, grade_now)
        self.ratios = [0.0] + [float(x) for x in c.ratios]  # index = gear (0: neutral)
        self.gb_ratios = [0.0] + [float(x) for x in p.driveline.gear_ratios]
        self.inv_ratios = [0.0] + [1.0 / float(x) for x in c.ratios]
        r_w, j_m = p.vehicle.wheel_radius_m, c.inertias.motor_side_kg_m2
        # per gear: the tractive force per newton-metre of motor torque, and the motor-side inertia as a mass
        self.force_per_nm = [driveline.driving_force_n(1.0, i, c.eta, r_w) for i in self.ratios]
        self.motor_side_kg = [vehicle.motor_side_mass_kg(j_m, i, r_w) for i in self.ratios]
        self.brake_force_max_n = step_constants(c, dt_c).brake_force_max_n
        self.command = step_command(c, dt_c)
        m = p.motor
        self.drive_envelope = (m.peak_torque_nm, m.peak_power_w, m.max_speed_rad_s, c.taper_rad_s)
        self.regen_envelope = (m.regen_peak_torque_nm, m.regen_peak_power_w, m.max_speed_rad_s, c.taper_rad_s)
        # the gear strategy's per-step choice, and the demand it chooses for
        self.time_s, self.shift_time_s, self.schedule = t_abs, p.gears.shift_time_s, c.schedule
        self.standstill_mps = p.gears.standstill_kph * KPH_TO_MPS
        self.dwell_s, self.margin_w = p.gears.min_dwell_s, p.gears.optimal_margin_w
        self.want = strategy.shifter(self)
        planned = strategy.planned(t_abs[:1], self.shift_time_s)
        self.gear0 = int(planned[0]) if planned is not None and n else 1

    def by_gear(self, v: float, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-gear motor electrical power, feasibility and shortfall power for the driver's present
        demand (the backward model's physics, `powertrain_point`): what the optimal strategy compares."""
        c = self.c
        ratios, r_w = c.ratios, c.params.vehicle.wheel_radius_m
        pt = powertrain_point(c, np.full(ratios.shape, v), np.zeros(ratios.shape), np.full(ratios.shape, f * r_w), ratios)
        feasible = (pt["shortfall_torque_nm"] <= SHORTFALL_TOL_NM) & ~pt["overspeed"]
        return pt["motor_power_elec_w"], feasible, np.maximum(pt["shortfall_torque_nm"], 0.0) * v / r_w


STEP_LOG = ("speed_mps", "pedal", "motor_speed_rad_s", "motor_torque_nm", "motor_loss_w", "driveline_loss_w",
            "friction_brake_loss_w", "road_load_power_w", "battery_current_a", "battery_voltage_v", "battery_it_ah",
            "battery_loss_w", "battery_internal_power_w", "battery_terminal_power_w", "driver_force_n",
            "regen_refused_w", "wheel_speed_left_rad_s", "wheel_speed_right_rad_s", "motor_speed_end_rad_s", "gear",
            "shifting", "full_pedal") + tuple("battery_" + f for f in batt.StepFlags._fields)
"""The named columns of the step log: one row per control step (`_drive`), in this order. Powers are the
work of their step / dt (motor and driveline speeds the step's mean); `battery_it_ah` is the charge drawn at
the end of the step (the SOC follows from it, `battery.state_of_charge`); the battery's flags say which limit bound."""


class _Run(NamedTuple):
    log: list[tuple]  # one row of STEP_LOG per control step
    traj: np.ndarray | None  # qpos at the start of every step and after the last
    events: list[tuple[int, int]]  # (step, gear) of every engagement (0: the box goes to neutral)
    e_sync: list[float]  # the synchroniser's energy [J], summed over the engagements
    ke0: float  # kinetic energy at the start [J]


def _gear_stepper(sim: Any, plan: _Plan, events: list, e_sync: list) -> Callable[[int, float, float, float], tuple]:
    """The gear step of the loop: the strategy's gear; a change disengages the gearbox for the shift time
    (a torque gap), then engages the new gear with an ideal synchroniser (its energy is booked in e_sync).

    Returns step(k, t, v, f_ff) -> (engaged gear, 0 = none; the gear to come, 0 = none; time until the rotor
    must be at that gear's speed, or the neutral spin-down time)."""
    want, follows_plan, shift_time = plan.want, plan.strategy.follows_plan, plan.shift_time_s
    dwell, spin_s = plan.dwell_s, plan.p.gears.neutral_spin_down_s
    gear, next_gear, shift_until, last_shift = plan.gear0, plan.gear0, -1.0, -1e9

    def step(k: int, t: float, v: float, f: float) -> tuple[int, int, float]:
        nonlocal gear, next_gear, shift_until, last_shift
        if shift_until >= 0.0:
            if t >= shift_until - 1e-9:
                e_sync[0] += sim.engage(next_gear, sync=True)
                gear, shift_until, last_shift = next_gear, -1.0, t
                events.append((k, gear))
        else:
            g = want(k, v, f)
            if g != gear and (follows_plan or t - last_shift >= dwell):
                if g == 0 or gear == 0 or shift_time <= 0.0:
                    e_sync[0] += sim.engage(g, sync=True)
                    gear, last_shift = g, t
                    events.append((k, gear))
                else:
                    sim.disengage()
                    next_gear, shift_until = g, t + shift_time
                    events.append((k, 0))
        if shift_until >= 0.0:
            return 0, next_gear, shift_until - t
        return gear, 0, spin_s

    return step


def _drive(plan: _Plan, sim: Any, record: bool, bar: Any, clock: dict[str, float]) -> _Run:
    """The control steps: read state -> gear step -> driver -> command -> apply loads -> step -> log."""
    p, c, n, dt, nsub = plan.p, plan.c, plan.n, plan.dt_s, plan.nsub
    events: list[tuple[int, int]] = []
    e_sync = [sim.engage(plan.gear0, sync=True)]
    ke0 = sim.kinetic_energy_j()
    gear_step, command = _gear_stepper(sim, plan, events, e_sync), plan.command
    driver = PIDriver(PIDriverGains.from_params(p.driver))
    driver.reset()
    update, env, sync = driver.update, torque_limit_nm, rotor_sync_fraction
    force_per_nm, motor_side_kg, charge_of = plan.force_per_nm, plan.motor_side_kg, batt.power_limits_w
    env_up, env_lo, regen_on, w_max = plan.drive_envelope, plan.regen_envelope, p.motor.regen_peak_torque_nm > 0, p.motor.max_speed_rad_s
    bstate, bpar, blim, bstep = batt.BatteryState.from_soc(p.battery.soc_initial, c.battery), c.battery, c.battery_limits, batt.battery_step
    ratios, inv_ratios, gb_ratios, j_m = plan.ratios, plan.inv_ratios, plan.gb_ratios, c.inertias.motor_side_kg_m2
    road, absorber, v_still, f_brake_max = c.road, road_load.absorber_force_n, p.simulation.standstill_mps, plan.brake_force_max_n
    loss_at, loss_idle = c.motor_map.loss_scalar_w, c.motor_map.loss_scalar_w(0.0, 0.0)
    t_rel, v_ref, v_ahead, a_ref, f_ff0, f_grade = (np.asarray(x, dtype=float).tolist() for x in (
        plan.t_rel, plan.v_ref, plan.v_ahead, plan.a_ref, plan.f_ff0, plan.f_grade))
    read_state, step, apply_loads, qpos = sim.state_reader(), sim.step, sim.apply_loads, sim.data.qpos
    traj = np.zeros((n + 1, sim.model.nq), dtype=np.float64) if record else None
    rows: list[tuple] = [()] * n
    state = read_state()
    wm_prev, t_mj, t_loop, cpu_loop = state[2], 0.0, _time.perf_counter(), _time.process_time()
    for k in range(n):
        t = t_rel[k]
        v, x_m, wm, th_m, th_g, wl, wr, al, ar = state  # at the start of the step
        if traj is not None:
            traj[k] = qpos
        g, nxt, t_left = gear_step(k, t, v, f_ff0[k])
        i_tot = ratios[g]
        t_up = env(wm, *env_up) if g else 0.0
        t_lo = env(wm, *env_lo) if g and regen_on else 0.0
        f_max = t_up * force_per_nm[g]
        ff = f_ff0[k] + motor_side_kg[g] * a_ref[k]
        pedal = update(dt, t, v, v_ref[k], v_ahead[k], ff, f_max if f_max > 1e-6 else 1e-6, f_brake_max)
        # the battery's charge acceptance, where the motor may regenerate
        p_chg = (charge_of(bstate.it_ah, min(bstate.i_filt_a, 0.0) - 1e-9, bpar, blim)[0]
                 if pedal < 0.0 and g and v > 0.0 else math.inf)
        t_m, t_fric, tau_loss = command(pedal, v, wm, (wm - wm_prev) / dt, i_tot, inv_ratios[g], gb_ratios[g], t_up,
                                        t_lo, p_chg)
        if not g:  # neutral: the motor turns the rotor to the coming gear's speed, or to rest (synchroniser)
            t_m = j_m * (ratios[nxt] * 0.5 * (wl + wr) - wm) * sync(dt, t_left) / dt
            t_m = min(max(t_m, -env(wm, *env_lo) if regen_on else 0.0), env(wm, *env_up))
        f_abs = absorber(v, road, v_still) + f_grade[k]  # the dyno absorber: road load (+ grade) at the rollers
        apply_loads(t_m, tau_loss, t_fric, -f_abs)
        t_mj -= _time.perf_counter()
        step(nsub)
        t_mj += _time.perf_counter()
        state = read_state()
        _, x_1, wm_1, th_m1, th_g1, wl_1, wr_1, al_1, ar_1 = state  # at the end of the step
        # the work of every applied torque over the step (exact for a zero-order hold) and the battery
        d_m = th_m1 - th_m
        wm_avg = d_m / dt
        p_loss = loss_at(wm_avg, t_m) if (g or t_m != 0.0) else loss_idle
        p_e = t_m * d_m / dt + p_loss
        i_a, v_t, e_v, loss_b, flags = bstep(bstate, p_e, dt, bpar, blim)
        p_acc = v_t * i_a
        refused = p_acc - p_e if p_acc > p_e + 1e-9 else 0.0  # charge refused: it goes to the friction brakes
        wm_prev = wm
        rows[k] = (v, pedal, wm_avg, t_m, p_loss, -tau_loss * (th_g1 - th_g) / dt,
                   -0.5 * t_fric * ((al_1 - al) + (ar_1 - ar)) / dt + refused, f_abs * (x_1 - x_m) / dt, i_a, v_t,
                   bstate.it_ah, loss_b, e_v * i_a, p_acc, driver.force_desired_n, refused,
                   wl_1, wr_1, wm_1, g, nxt > 0, pedal >= 0.999 or (pedal >= 0.0 and g > 0 and wm > w_max), *flags)
        if bar is not None and k % 200 == 0:
            bar.update(min(200, n - k))
    clock.update(loop=_time.perf_counter() - t_loop, loop_cpu=_time.process_time() - cpu_loop, mujoco=t_mj)
    if bar is not None:
        bar.close()
    if traj is not None:
        traj[n] = qpos
    return _Run(rows, traj, events, e_sync, ke0)


def _series(plan: _Plan, cycle: Cycle, rows: list[tuple], sim: Any) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The time series of a run from its step log (the columns of STEP_LOG), and the energy sums of the audit."""
    p, c, n, dt_c = plan.p, plan.c, plan.n, plan.dt_s
    table = np.array(rows, dtype=float).reshape(n, len(STEP_LOG)).T.copy()
    log = dict(zip(STEP_LOG, table))
    # energy sums of the audit, from the per-step logs (each entry is work / dt of its step)
    sums = {key: float(log[col].sum() * dt_c) for key, col in (
        ("batt", "battery_internal_power_w"), ("road", "road_load_power_w"), ("drv", "driveline_loss_w"),
        ("mot", "motor_loss_w"), ("bat", "battery_loss_w"), ("refused", "regen_refused_w"))}
    sums["brk"] = float(log["friction_brake_loss_w"].sum() * dt_c) - sums["refused"]
    mech = log["motor_torque_nm"] * log["motor_speed_rad_s"]  # = torque x angle step / dt
    # power through the tyres into the roller (dyno) or the road: road load + the change of kinetic
    # energy of what the rollers simulate (translating van + front wheels), per control step
    m_trans = vehicle.roller_simulated_mass_kg(p.vehicle.mass_kg, c.inertias.wheel_each_kg_m2, p.vehicle.wheel_radius_m)
    v_start = log["speed_mps"]
    v_end = np.append(v_start[1:], sim.vehicle_speed_mps()) if n else v_start
    series: dict[str, np.ndarray] = {"time_s": plan.t_abs, "speed_ref_mps": plan.v_ref}
    log["battery_soc"] = batt.state_of_charge(log.pop("battery_it_ah"), c.battery.q_ah)
    for name in STEP_LOG[:19]:
        name = "battery_soc" if name == "battery_it_ah" else name
        series[name] = log[name]
        if name == "motor_torque_nm":
            series["motor_power_mech_w"] = mech
        elif name == "motor_loss_w":
            series["motor_power_elec_w"] = mech + log["motor_loss_w"]
    series["wheel_power_w"] = log["road_load_power_w"] + 0.5 * m_trans * (v_end**2 - v_start**2) / dt_c
    series["gear"] = log["gear"].astype(int)
    if any(cycle.phase):  # the cycle phase of each control step (the label of the sample at or before it)
        idx = np.clip(np.searchsorted(cycle.time_s, plan.t_abs, side="right") - 1, 0, len(cycle.phase) - 1)
        series["phase"] = np.asarray(cycle.phase, dtype=object)[idx]
    series["shifting"] = log["shifting"].astype(bool)
    series["dt_s"] = np.full(n, dt_c)
    for name in batt.StepFlags._fields:
        if name != "soc_limit":
            series["battery_" + name] = log["battery_" + name].astype(bool)
    series["speed_kph"] = series["speed_mps"] * MPS_TO_KPH
    series["full_pedal"] = log["full_pedal"].astype(bool)  # for the summary (popped there)
    return series, sums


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
    # the same verdict with the steps it cannot follow taken as driven (the trace the van's power allows):
    # tells a failure of the van's power from one of the driver
    if cannot.any():
        j_own = j2951_metrics(t, np.where(cannot, v, vr), v, c.road.f0_n, c.road.f1_n_per_mps, c.road.f2_n_per_mps2,
                              p.vehicle.mass_kg)
        dq_own = gtr15_drive_quality(j_own)
    else:
        j_own, dq_own = j, dq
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
                               "max_below_band_kmh": e["max_deviation_kmh"],
                               # the part of the excursion where the van cannot follow (full pedal, behind)
                               "cannot_follow_s": min(float(np.sum(dt_c * (cannot & (t > e["start_s"] - dt_c)
                                                                           & (t < e["end_s"])))),
                                                      e["end_s"] - e["start_s"])}
                              for e in behind[:50]],
        },
        "drive_quality": {**{k: j[k] for k in ("ER_pct", "DR_pct", "EER_pct", "ASCR_pct", "IWR_pct", "RMSSE_kmh")},
                          "iwr_pass": dq["iwr_pass"], "rmsse_pass": dq["rmsse_pass"], "pass": dq["pass"],
                          "where_it_can_follow": {"IWR_pct": j_own["IWR_pct"], "RMSSE_kmh": j_own["RMSSE_kmh"],
                                                  "pass": dq_own["pass"]}},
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
