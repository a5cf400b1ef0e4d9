"""The shared powertrain layer: one operating-point solver for both models.

Given the vehicle speed, acceleration, the wheel torque the driven wheels must deliver and the
engaged gear's overall ratio, `powertrain_point` solves the motor operating point within its
envelope, the regeneration/friction split and every power term, with the equations of
`twin.physics`. The backward model calls it on whole traces (arrays), the forward model's optimal
gear choice on one speed and all gears at once.

The forward model's control step has its own entry, `step_command` (pedal and state -> motor, friction
and loss torques), written once for floats (the step loop) and arrays (tests, analyses) in the way of
`twin.physics.battery`; and the rotor synchroniser in neutral, `rotor_sync_fraction`, is the one law both
models turn the rotor by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from twin.components import Components, build_components
from twin.config import VehicleParams
from twin.physics import braking, driveline, motor, road_load, vehicle

SHORTFALL_TOL_NM = 1e-6  # wheel torque shortfall below this is numerical noise


def wheel_force_demand_n(c: Components, speed_mps: np.ndarray, accel_mps2: np.ndarray,
                         grade: np.ndarray) -> np.ndarray:
    """Force the wheels must deliver to follow the trace: road load + grade + wheel-side inertia [N]."""
    return vehicle.tractive_force_n(c.params, speed_mps, accel_mps2, grade, total_ratio=0.0, road=c.road)


def powertrain_point(c: Components, speed_mps: np.ndarray, accel_mps2: np.ndarray, wheel_torque_nm: np.ndarray,
                     ratio: np.ndarray, regen_allowed: np.ndarray | float = 1.0,
                     with_losses: bool = True, rotor: tuple | None = None) -> dict[str, np.ndarray]:
    """Solve one operating point per element: motor torque within its envelope, brake split, powers.

    Args:
        c: component models.
        speed_mps: vehicle speed (>= 0).
        accel_mps2: vehicle acceleration.
        wheel_torque_nm: total torque the driven wheels must deliver (demand; braking < 0).
        ratio: overall ratio motor/wheel of the engaged gear; 0 = disconnected (neutral, clutch out).
        regen_allowed: 1 where the battery accepts charge, 0 where it does not.
        with_losses: also evaluate the motor loss map (not needed to rank feasibility).
        rotor: optional (w_start, w_end, dt): the rotor's speed at the start and end of each interval
            (the start is where the previous interval left it, so a gear change shows as a jump the
            motor must make up, as in the forward model's active synchronisation; in neutral the
            motor alone turns the rotor). Without it the rotor follows the gear: J alpha.

    Returns:
        Arrays: motor speed/torque, gearbox input torque, motor-side wheel torque, friction torque,
        achieved wheel torque, shortfall, and (with_losses) every power term [W].
    """
    p = c.params
    m = p.motor
    r = p.vehicle.wheel_radius_m
    j_m = c.inertias.motor_side_kg_m2
    connected = ratio > 0.0
    w_wheel = speed_mps / r
    w_m = driveline.motor_speed_rad_s(w_wheel, ratio)
    braking_w = wheel_torque_nm < 0.0
    t_target = braking.regen_target_wheel_torque_nm(wheel_torque_nm, speed_mps, p.braking)
    t_target = np.where(braking_w, t_target * regen_allowed, t_target)
    t_gb_des = driveline.input_torque_from_wheel_nm(t_target, ratio, c.eta)
    if rotor is None:
        t_in = (j_m / r * accel_mps2) * ratio  # J alpha
        t_free = 0.0
        w_mot = w_m
    else:
        w_s, w_e, dt_s = rotor
        p_rot = (0.5 * j_m) * (w_e * w_e - w_s * w_s) / dt_s  # the rotor's kinetic-energy change per second
        w_rot = 0.5 * (w_s + w_e)
        t_in = np.divide(p_rot, w_m, out=np.zeros(np.broadcast(p_rot, w_m).shape), where=connected & (w_m > 1e-9))
        t_free = np.divide(p_rot, w_rot, out=np.zeros(t_in.shape), where=~connected & (w_rot > 1e-9))
        w_mot = np.where(connected, w_m, w_rot)
    # braking: the rotor's own deceleration is braking like the wheels' demand, so the motor regenerates
    # the same share of it (share x fade x allowed) and the gearbox passes the rest to the friction
    # brakes, as in the forward model (there the fade acts on the whole braking torque); a rotor that
    # speeds up (a downshift) is the motor's to drive. The share is the one the blending gave the wheels.
    slowing = braking_w & (t_in < 0.0)
    s_regen = np.divide(t_target, wheel_torque_nm, out=np.ones(np.broadcast(t_target, slowing).shape), where=slowing)
    t_m_des = np.where(connected, t_in * s_regen + t_gb_des, t_free)
    t_up = c.drive_torque_limit_nm(w_mot)
    if m.regen_peak_torque_nm == m.peak_torque_nm and m.regen_peak_power_w == m.peak_power_w:
        t_lo = -t_up  # a symmetric machine: the same envelope generating
    else:
        t_lo = -c.regen_torque_limit_nm(w_mot)
    t_m = np.minimum(np.maximum(t_m_des, t_lo), t_up)
    out = with_motor_torque(c, speed_mps, wheel_torque_nm, ratio, w_m, w_mot, t_in, t_m, with_losses)
    out["motor_torque_demand_nm"] = t_m_des
    return out


def with_motor_torque(c: Components, speed_mps: np.ndarray, wheel_torque_nm: np.ndarray, ratio: np.ndarray,
                      w_m: np.ndarray, w_mot: np.ndarray, t_in: np.ndarray, t_m: np.ndarray,
                      with_losses: bool = True) -> dict[str, np.ndarray]:
    """The rest of an operating point once the motor torque is fixed: gearbox and wheel torques, brake
    split, shortfall and (with_losses) every power term. `w_m` is the gearbox input speed, `w_mot` the
    motor's, `t_in` the rotor's inertia torque (geared; 0 in neutral); `powertrain_point` gives them."""
    connected = ratio > 0.0
    t_gb = np.where(connected, t_m - t_in, 0.0)
    t_w_mot = driveline.wheel_torque_from_input_nm(t_gb, ratio, c.eta)  # 0 where disconnected (t_gb = 0)
    t_fric = braking.friction_brake_torque_nm(wheel_torque_nm, t_w_mot)
    t_ach = t_w_mot + t_fric
    out = {
        "motor_speed_rad_s": w_mot,
        "gearbox_input_speed_rad_s": w_m,
        "motor_side_inertia_power_w": np.where(connected, t_in * w_m, t_m * w_mot),
        "motor_torque_nm": t_m,
        "gearbox_input_torque_nm": t_gb,
        "wheel_torque_motor_nm": t_w_mot,
        "friction_brake_torque_nm": t_fric,
        "wheel_torque_nm": t_ach,
        "shortfall_torque_nm": wheel_torque_nm - t_ach,
        "overspeed": w_m > c.params.motor.max_speed_rad_s,
    }
    if with_losses:
        add_powers(c, out, speed_mps)
    return out


def add_powers(c: Components, pt: dict[str, np.ndarray], speed_mps: np.ndarray) -> dict[str, np.ndarray]:
    """Every power term [W] of operating points solved by `powertrain_point` (in place, returned); the
    inertia and driveline terms were solved with the torques."""
    r = c.params.vehicle.wheel_radius_m
    w_m, t_m = pt["motor_speed_rad_s"], pt["motor_torque_nm"]
    w_wheel = speed_mps / r
    p_mech = t_m * w_m
    loss = c.motor_map.loss_w(w_m, t_m)
    pt.update({
        "motor_power_mech_w": p_mech,
        "motor_loss_w": loss,
        "motor_power_elec_w": p_mech + loss,
        "driveline_loss_w": driveline.driveline_loss_w(pt["gearbox_input_torque_nm"], pt["gearbox_input_speed_rad_s"],
                                                       c.eta),
        "friction_brake_loss_w": -pt["friction_brake_torque_nm"] * w_wheel,
        "wheel_power_w": pt["wheel_torque_nm"] * w_wheel,
    })
    return pt


def feasible_by_gear(c: Components, v: np.ndarray, a: np.ndarray, t_w: np.ndarray,
                      ratios: np.ndarray) -> np.ndarray:
    """Whether each gear (overall ratios > 0, leading axis) can deliver the wheel torque at each interval
    (lean: envelope check only, no losses).

    The motor must give T = J_m a i / r + max(T_w, 0) / (i eta) at w = v i / r, within its envelope
    and its speed limit.
    """
    r = c.params.vehicle.wheel_radius_m
    w_m = (v / r) * ratios
    t_m = (c.inertias.motor_side_kg_m2 / r * a) * ratios
    t_m += (np.maximum(t_w, 0.0) / c.eta) / ratios
    m = c.params.motor
    return motor.within_envelope(t_m, w_m, m.peak_torque_nm, m.peak_power_w, m.max_speed_rad_s, SHORTFALL_TOL_NM)


def wheel_force_available_n(p: "VehicleParams", speed_mps: np.ndarray, total_ratio: float) -> np.ndarray:
    """Largest tractive force the motor can put on the road at a speed in a gear [N]."""
    c = build_components(p)
    w_m = np.asarray(speed_mps) / p.vehicle.wheel_radius_m * total_ratio
    return driveline.driving_force_n(c.drive_torque_limit_nm(w_m), total_ratio, c.eta, p.vehicle.wheel_radius_m)


def top_speed_mps(p: "VehicleParams", total_ratio: float, loaded: bool = True, v_max_mps: float = 80.0,
                  refine: bool = False) -> float:
    """Top speed in a gear: the largest speed where the available force covers the road load
    (`loaded`) or, with the dyno unloaded, where the motor still gives torque (speed limit).

    The search runs on a grid of 1 mm/s; `refine` interpolates the force balance between the last grid
    point that holds and the next (or takes the speed limit itself), so that the top speed moves smoothly
    with the parameters (a fit's finite differences need that)."""
    c = build_components(p)
    v = np.linspace(0.0, v_max_mps, 80001)
    avail = wheel_force_available_n(p, v, total_ratio)
    need = road_load.road_load_force_n(v, c.road) if loaded else np.zeros_like(v)
    ok = (avail > need) & (v / p.vehicle.wheel_radius_m * total_ratio <= p.motor.max_speed_rad_s)
    if not ok.any():
        return 0.0
    k = int(np.flatnonzero(ok)[-1])
    if not refine or k + 1 >= v.size:
        return float(v[k])
    m0, m1 = avail[k] - need[k], avail[k + 1] - need[k + 1]
    cross = v[k] + (v[k + 1] - v[k]) * m0 / (m0 - m1) if m1 <= 0.0 else math.inf
    v_limit = p.motor.max_speed_rad_s * p.vehicle.wheel_radius_m / total_ratio
    return float(min(cross, v_limit))


# ---------------------------------------------------------------------------------------------
# The forward model's control step: one form for floats and arrays


def rotor_sync_fraction(dt_s, time_left_s):  # noqa: ANN001, ANN201 - float or array in, same out
    """The motor controller's law for the rotor in neutral (active synchronisation), for both models: over a
    step of `dt_s` it closes this fraction of the gap between the rotor's speed and its target, which it
    reaches `time_left_s` from now at a steady rate (at the end of a shift's torque gap: the next gear's
    speed; with no gear to come: rest, `gears.neutral_spin_down_s` ahead); never in less than one step.

    The forward model asks the motor for J (w_target - w) f / dt; the backward model's rotor speeds are
    the same law applied step after step (a product of (1 - f)).
    """
    if isinstance(dt_s, float):
        return dt_s / (time_left_s if time_left_s > dt_s else dt_s)
    return np.asarray(dt_s, dtype=float) / np.maximum(time_left_s, dt_s)


@dataclass(frozen=True)
class StepConstants:
    """What `step_command` needs of the van, taken from the components once per run."""

    eta: float  # driveline efficiency
    brake_force_max_n: float  # the braking force of a full brake pedal (friction_max_decel x mass)
    wheel_radius_m: float
    regen_share: float
    m_stop_kg: float  # the equivalent mass (1st gear) the stop clamp brings to rest within one step
    motor_side_kg_m2: float
    dt_s: float
    braking: Any  # twin.config.Braking (the regeneration fade)


def step_constants(c: Components, dt_s: float) -> StepConstants:
    p = c.params
    return StepConstants(eta=float(c.eta), brake_force_max_n=p.braking.friction_max_decel_mps2 * p.vehicle.mass_kg,
                         wheel_radius_m=p.vehicle.wheel_radius_m, regen_share=p.braking.regen_share,
                         m_stop_kg=float(vehicle.equivalent_mass_kg(p, float(c.ratios[0]))),
                         motor_side_kg_m2=c.inertias.motor_side_kg_m2, dt_s=float(dt_s), braking=p.braking)


def _step_equations(k: StepConstants, maximum: Callable, minimum: Callable, copysign: Callable, offered: Callable,
                    loss_torque: Callable, charge_limited: Callable, floats: bool) -> SimpleNamespace:
    """The control step's equations for one van on the given functions (builtins and `math` for floats, numpy
    for arrays): the branches are `maximum`, `minimum` and products with conditions. The one `if` is a
    shortcut of the float form: the braking terms are zero wherever the pedal does not brake, and it skips
    them there (the tests compare both forms)."""
    eta, j_m, friction = k.eta, k.motor_side_kg_m2, braking.friction_brake_torque_nm
    brake_torque_max_nm = k.brake_force_max_n * k.wheel_radius_m
    stop_nm_per_mps = k.m_stop_kg * k.wheel_radius_m / k.dt_s

    def brake(pedal, v, wm, ratio, inv_ratio, t_lo, p_charge_max):  # noqa: ANN001, ANN202
        # braking demand at the wheels (<= 0): the share x fade offered to regeneration, through the driveline
        # braking (T_gb = T_w eta / i, as `driveline.input_torque_from_wheel_nm`), within the generating envelope
        # and the battery's charge acceptance
        t_w_dem = minimum(pedal, 0.0) * brake_torque_max_nm
        t_m = maximum(t_w_dem * (offered(v) * (v > 0.0)) * eta * inv_ratio, -t_lo)
        t_m = charge_limited(wm, t_m, p_charge_max)
        # the friction brakes take the rest (the motor's part at the wheels T_gb i / eta, as
        # `driveline.wheel_torque_from_input_nm`), and only stop the van, never drive it backwards
        t_fric = friction(t_w_dem, t_m * ratio / eta, minimum)
        return t_m, maximum(t_fric, -stop_nm_per_mps * maximum(v, 0.0))

    def command(pedal, v, wm, alpha, ratio, inv_ratio, gb_ratio, t_up, t_lo, p_charge_max):  # noqa: ANN001, ANN202
        if floats and pedal >= 0.0:  # no braking: its terms are zero (the float form skips them)
            t_regen = t_fric = 0.0
        else:
            t_regen, t_fric = brake(pedal, v, wm, ratio, inv_ratio, t_lo, p_charge_max)
        t_m = maximum(pedal, 0.0) * t_up + t_regen  # the accelerator: its fraction of the motoring envelope
        # driveline loss torque on the gearbox output, opposing the rotation, on the torque the motor side
        # sends into the gearbox (the motor's less its rotor's inertia torque); 0 in neutral (gb_ratio 0)
        t_loss = -copysign(loss_torque(t_m - j_m * alpha, eta) * gb_ratio, wm) * (abs(wm) > 1e-6)
        return t_m, t_fric, t_loss

    return SimpleNamespace(command=command, brake=brake)


def _charge_limited_float(motor_map: Any) -> Callable:
    loss_at, generating = motor_map.loss_scalar_w, motor_map.generating_torque_for_power_nm

    def charge_limited(wm: float, t_m: float, p_max: float) -> float:
        # (losses only make the electrical power larger: check them only if the shaft power exceeds the limit)
        if t_m * wm < -p_max and t_m * wm + loss_at(wm, t_m) < -p_max:
            # scale the regenerative torque back so that the electrical power fits
            return float(generating(np.array([wm]), np.array([-p_max]), np.array([t_m]))[0])
        return t_m

    return charge_limited


def _charge_limited_array(motor_map: Any) -> Callable:
    def charge_limited(wm: np.ndarray, t_m: np.ndarray, p_max: np.ndarray) -> np.ndarray:
        wm, t_m, p_max = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (wm, t_m, p_max)))
        over = (t_m * wm < -p_max) & (t_m * wm + motor_map.loss_w(wm, t_m) < -p_max)
        if not over.any():
            return t_m
        out = np.array(t_m)
        out[over] = motor_map.generating_torque_for_power_nm(wm[over], -p_max[over], t_m[over])
        return out

    return charge_limited


def step_command(c: Components, dt_s: float, array: bool = False) -> Callable:
    """The forward model's control step for one van and control step `dt_s`, on floats (default) or arrays:

        command(pedal, speed_mps, motor_speed_rad_s, motor_accel_rad_s2, ratio, inverse_ratio, gearbox_ratio,
                drive_limit_nm, regen_limit_nm, charge_limit_w) -> (motor_nm, friction_nm, loss_nm)

    `ratio` is the engaged gear's overall ratio and `inverse_ratio` its inverse (both 0 in neutral),
    `gearbox_ratio` its gearbox ratio (the loss torque acts on the gearbox output); the limits are the
    motoring and generating envelopes at the motor speed (magnitudes) and the battery's charge acceptance
    [W, >= 0; inf: none]. Returns the motor torque (accelerator: the pedal's fraction of the envelope;
    brake: regeneration first, `twin.physics.braking`), the friction torque at the wheels (<= 0, never beyond
    stopping the van within the step) and the driveline loss torque on the gearbox output
    (`twin.physics.driveline`).
    """
    k = step_constants(c, dt_s)
    if array:
        eq = _step_equations(k, np.maximum, np.minimum, np.copysign, braking.regen_offered_of(c.params.braking),
                             driveline.loss_torque_nm, _charge_limited_array(c.motor_map), False)
    else:
        eq = _step_equations(k, max, min, math.copysign, braking.regen_offered_of(c.params.braking, array=False),
                             driveline.loss_torque_nm, _charge_limited_float(c.motor_map), True)
    return eq.command
