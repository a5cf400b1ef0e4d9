"""Road load: rolling resistance, aerodynamic drag, grade, and the dyno's F0 + F1 v + F2 v^2 form.

Sign convention: a road-load force is positive when it opposes forward motion (v >= 0). Grades are
given as rise over run (tan of the slope angle psi); positive = uphill. Equation numbers refer to the
study (shared/reference/paper.md, Sec. 4.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from twin.config import VehicleParams
from twin.units import MPS_TO_KPH


def rolling_resistance_n(mass_kg: float, rolling_resistance_coef: float, gravity_mps2: float) -> float:
    """Eq. (1): F_rr = mu_rr m g [N] (level road; on the slopes of the cycles cos(psi) > 0.995)."""
    return rolling_resistance_coef * mass_kg * gravity_mps2


def aero_drag_coef_n_per_mps2(air_density_kg_m3: float, drag_coef: float, frontal_area_m2: float) -> float:
    """Eq. (2) coefficient: F_ad = (rho A C_d / 2) v^2, so F2 = rho A C_d / 2 [N/(m/s)^2]."""
    return 0.5 * air_density_kg_m3 * drag_coef * frontal_area_m2


def grade_force_n(mass_kg: float, gravity_mps2: float, grade: ArrayLike) -> np.ndarray:
    """Eq. (3): F_hc = m g sin(psi), psi = arctan(grade) [N]; positive uphill.

    Evaluated as sin(arctan(x)) = x / sqrt(1 + x^2), the same value without two transcendental
    functions.
    """
    x = np.asarray(grade, dtype=float)
    return (mass_kg * gravity_mps2) * x / np.sqrt(1.0 + x * x)


@dataclass(frozen=True, slots=True)
class RoadLoadCoefficients:
    """Dyno road-load law F(v) = f0 + f1 v + f2 v^2 with v in m/s (SI form of the WLTP f0/f1/f2).

    `standstill_mps` ramps the constant term in over |v| < standstill_mps (see `road_load_force_n`);
    None is the bare law with f0 sgn(v) (coefficient tables, fits on speed bands well above standstill).
    """

    f0_n: float
    f1_n_per_mps: float
    f2_n_per_mps2: float
    standstill_mps: float | None = None

    def as_kph(self) -> tuple[float, float, float]:
        """(f0 [N], f1 [N/(km/h)], f2 [N/(km/h)^2]), the units of WLTP road-load tables."""
        return self.f0_n, self.f1_n_per_mps / MPS_TO_KPH, self.f2_n_per_mps2 / MPS_TO_KPH**2

    @classmethod
    def from_kph(cls, f0_n: float, f1_n_per_kph: float, f2_n_per_kph2: float) -> RoadLoadCoefficients:
        """The SI coefficients of a WLTP road-load table's (f0 [N], f1 [N/(km/h)], f2 [N/(km/h)^2])."""
        return cls(float(f0_n), float(f1_n_per_kph) * MPS_TO_KPH, float(f2_n_per_kph2) * MPS_TO_KPH**2)


def road_load_coefficients(p: VehicleParams) -> RoadLoadCoefficients:
    """F0/F1/F2 from the parameter file; a null coefficient is derived from eq. (1) / eq. (2)."""
    rl, v, env = p.road_load, p.vehicle, p.environment
    f0 = rl.f0_n if rl.f0_n is not None else rolling_resistance_n(
        v.mass_kg, v.rolling_resistance_coef, env.gravity_mps2)
    f1 = rl.f1_n_per_mps if rl.f1_n_per_mps is not None else 0.0
    f2 = rl.f2_n_per_mps2 if rl.f2_n_per_mps2 is not None else aero_drag_coef_n_per_mps2(
        env.air_density_kg_m3, v.drag_coef, v.frontal_area_m2)
    return RoadLoadCoefficients(float(f0), float(f1), float(f2), float(p.simulation.standstill_mps))


def road_load_force_n(speed_mps: ArrayLike, c: RoadLoadCoefficients) -> np.ndarray:
    """Level-road resistance F = f0 s(v) + f1 v + f2 v |v| [N], opposing motion, on arrays.

    s(v) = clip(v / standstill_mps, -1, 1): the constant term vanishes at standstill (a van at rest needs
    no tractive force) and is ramped in over |v| < standstill_mps, so that the force is continuous in v.
    Both models use this law (the forward model through `absorber_force_n`, its float form): a speed
    of 1e-14 m/s left by the integrator at a stop costs 1e-13 of f0, not all of it. With
    `c.standstill_mps` None it is the bare law f0 sgn(v).
    """
    v = np.asarray(speed_mps, dtype=float)
    s = np.clip(v / c.standstill_mps, -1.0, 1.0) if c.standstill_mps is not None else np.sign(v)
    return c.f0_n * s + c.f1_n_per_mps * v + c.f2_n_per_mps2 * v * np.abs(v)


def absorber_force_n(speed_mps: float, c: RoadLoadCoefficients, standstill_mps: float) -> float:
    """`road_load_force_n` for a time-stepping model, on plain floats (the same law, written for the
    per-step path; tests check the two agree): the constant term ramped in over |v| < standstill_mps
    so that a van at rest is not pushed back and forth by the sign of f0 [N] (the van's:
    `simulation.standstill_mps`)."""
    v = speed_mps
    s = v / standstill_mps
    s = 1.0 if s > 1.0 else -1.0 if s < -1.0 else s
    return c.f0_n * s + c.f1_n_per_mps * v + c.f2_n_per_mps2 * v * abs(v)
