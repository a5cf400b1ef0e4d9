"""Longitudinal vehicle dynamics: mass factor, rotating inertias, tractive force and power, gradability.

Equation numbers refer to the study (shared/reference/paper.md, Sec. 4.1). The mass factor of eq. (5),
gamma_m = c_w + c_m (eps_g eps_d)^2, is split into the two physical parts it stands for, so that the
backward model and the MuJoCo model can carry the same inertias:

* wheels: J_wheels = (c_w - 1) m r^2 in total, acting at wheel speed;
* parts turning at motor speed (rotor, gearbox input): J_motor = c_m m r^2, acting at motor speed,
  which seen from the road is J_motor i^2 / r^2 = c_m m i^2.

The sum reproduces gamma_m m exactly in every gear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from twin.config import VehicleParams
from twin.physics import driveline, road_load


def mass_factor(total_ratio: ArrayLike, mass_factor_wheels: float, mass_factor_motor_coef: float) -> np.ndarray:
    """Eq. (5): gamma_m = 1.04 + 0.0025 (eps_g eps_d)^2 with the paper's coefficients (dimensionless)."""
    i = np.asarray(total_ratio, dtype=float)
    return mass_factor_wheels + mass_factor_motor_coef * i * i


@dataclass(frozen=True, slots=True)
class RotatingInertias:
    """Equivalent rotating inertias implied by eq. (5) [kg m^2]."""

    wheel_each_kg_m2: float  # each of the four wheels
    motor_side_kg_m2: float  # rotor + gearbox input shaft, at motor speed
    gearbox_output_kg_m2: float
    carrier_kg_m2: float

    @property
    def wheels_total_kg_m2(self) -> float:
        """All four wheels."""
        return 4.0 * self.wheel_each_kg_m2


def rotating_inertias(p: VehicleParams) -> RotatingInertias:
    """J_wheels = (c_w - 1) m r^2 shared by four wheels, J_motor = c_m m r^2 (see module docstring)."""
    m, r = p.vehicle.mass_kg, p.vehicle.wheel_radius_m
    return RotatingInertias(
        wheel_each_kg_m2=(p.vehicle.mass_factor_wheels - 1.0) * m * r * r / 4.0,
        motor_side_kg_m2=p.vehicle.mass_factor_motor_coef * m * r * r,
        gearbox_output_kg_m2=p.driveline.gearbox_output_inertia_kg_m2,
        carrier_kg_m2=p.driveline.carrier_inertia_kg_m2,
    )


def wheel_side_mass_kg(p: VehicleParams) -> float:
    """Translating mass plus the wheels' inertia seen at the road: m + J_wheels / r^2 = c_w m."""
    return p.vehicle.mass_kg * p.vehicle.mass_factor_wheels


def equivalent_mass_kg(p: VehicleParams, total_ratio: ArrayLike) -> np.ndarray:
    """gamma_m m: the whole van's inertia seen at the road in a gear of overall ratio i [kg]."""
    return p.vehicle.mass_kg * mass_factor(total_ratio, p.vehicle.mass_factor_wheels, p.vehicle.mass_factor_motor_coef)


def neutral_equivalent_mass_kg(p: VehicleParams) -> float:
    """The van's inertia at the road with the gearbox in neutral (a coast-down): m c_w + (J_gearbox_output
    i_fd^2 + J_carrier) / r^2 [kg] (the motor-speed parts are disconnected)."""
    j = rotating_inertias(p)
    r = p.vehicle.wheel_radius_m
    i_fd = p.driveline.final_drive_ratio
    return float(wheel_side_mass_kg(p) + (j.gearbox_output_kg_m2 * i_fd ** 2 + j.carrier_kg_m2) / r ** 2)


def tractive_force_n(p: VehicleParams, speed_mps: ArrayLike, accel_mps2: ArrayLike, grade: ArrayLike = 0.0,
                     total_ratio: ArrayLike = 0.0, road: road_load.RoadLoadCoefficients | None = None) -> np.ndarray:
    """Eq. (6): F_t = F_ad + F_rr + F_hc + F_net with F_net = gamma_m m a (eq. 4) [N].

    Rolling and aero terms come from the dyno coefficients F0 + F1 v + F2 v^2 (`road`, default from
    `p`; they reduce to eq. 1 and eq. 2 with the paper's data). `total_ratio` = 0 leaves out the
    motor-side inertia: the force the wheels must deliver when the model puts that inertia at the
    motor shaft (both models do).
    """
    c = road if road is not None else road_load.road_load_coefficients(p)
    return (road_load.road_load_force_n(speed_mps, c)
            + road_load.grade_force_n(p.vehicle.mass_kg, p.environment.gravity_mps2, grade)
            + equivalent_mass_kg(p, total_ratio) * accel_mps2)


def gradability_rad(p: VehicleParams, power_w: ArrayLike, speed_mps: ArrayLike, accel_mps2: ArrayLike = 0.0,
                    total_ratio: ArrayLike = 0.0) -> np.ndarray:
    """Eq. (8): psi_max = arcsin(P eta_t/(m g v) - rho A Cd v^2/(2 m g) - mu_rr - gamma_m a / g) [rad].

    The aero and rolling terms use the dyno coefficients (F0 + F1 v + F2 v^2)/(m g), which equal the
    paper's terms with its data. NaN where v = 0; -inf-like (clipped to -pi/2) when the van cannot
    hold the speed at all.
    """
    m, g = p.vehicle.mass_kg, p.environment.gravity_mps2
    v = np.asarray(speed_mps, dtype=float)
    c = road_load.road_load_coefficients(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (np.asarray(power_w, dtype=float) * driveline.efficiency(p) / (m * g * v)
             - road_load.road_load_force_n(v, c) / (m * g)
             - mass_factor(total_ratio, p.vehicle.mass_factor_wheels, p.vehicle.mass_factor_motor_coef)
             * np.asarray(accel_mps2, dtype=float) / g)
        out = np.arcsin(np.clip(x, -1.0, 1.0))
    return np.where(v > 0.0, out, np.nan)


def motor_side_mass_kg(motor_side_kg_m2: float, total_ratio, wheel_radius_m: float):  # noqa: ANN001, ANN201
    """The motor-side inertia seen at the wheels as a translating mass, J_m i^2 / r^2 [kg] (float or array)."""
    return motor_side_kg_m2 * total_ratio * total_ratio / (wheel_radius_m * wheel_radius_m)


def roller_simulated_mass_kg(mass_kg: float, wheel_each_kg_m2: float, wheel_radius_m: float) -> float:
    """What a 2WD dyno's rollers simulate at their surface: the translating van and the two front wheels,
    which stand still on the dyno, m + 2 J_wheel / r^2 [kg] (`twin.forward.sim`'s inertia simulation)."""
    return mass_kg + 2.0 * wheel_each_kg_m2 / wheel_radius_m**2
