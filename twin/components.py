"""The van's component models built once from its parameters, shared by the backward and forward models.

`build_components(params)` turns the validated parameters into ready-to-use objects (road-load
coefficients, inertias, motor loss map, battery constants, gear schedule). No equation is written
here: each object comes from its `twin.physics` module. Results are cached per parameter set, so a
sweep over many runs reads the motor map once.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin import gears
from twin.config import Battery, MotorLossModel, MotorMapGrid, VehicleParams
from twin.errors import TwinInputError, param
from twin.physics import battery, driveline, motor, road_load, vehicle


@dataclass(frozen=True, eq=False)
class Components:
    """Everything a model needs besides the cycle."""

    params: VehicleParams
    road: road_load.RoadLoadCoefficients
    inertias: vehicle.RotatingInertias
    ratios: np.ndarray  # overall ratio per gear, index 0 = 1st gear
    eta: float  # driveline efficiency
    motor_map: motor.MotorMap
    battery: battery.TremblayParams
    schedule: gears.ShiftSchedule

    @property
    def battery_limits(self) -> Battery:
        """The pack's operating limits: its parameter section (voltages, currents, SOC window)."""
        return self.params.battery

    @property
    def n_gears(self) -> int:
        """Number of forward gears."""
        return int(self.ratios.size)

    @property
    def taper_rad_s(self) -> float:
        """Width of the envelope's taper above the motor's speed limit [rad/s]."""
        m = self.params.motor
        return m.speed_limit_taper_fraction * m.max_speed_rad_s

    def drive_torque_limit_nm(self, motor_speed_rad_s):  # noqa: ANN001, ANN201 - float or array
        """Motoring envelope at a motor speed (magnitude)."""
        m = self.params.motor
        return motor.torque_limit_nm(motor_speed_rad_s, m.peak_torque_nm, m.peak_power_w, m.max_speed_rad_s,
                                     self.taper_rad_s)

    def regen_torque_limit_nm(self, motor_speed_rad_s):  # noqa: ANN001, ANN201
        """Generating envelope at a motor speed (magnitude)."""
        m = self.params.motor
        if m.regen_peak_torque_nm <= 0.0 or m.regen_peak_power_w <= 0.0:
            return np.zeros_like(np.asarray(motor_speed_rad_s, dtype=float))
        return motor.torque_limit_nm(motor_speed_rad_s, m.regen_peak_torque_nm, m.regen_peak_power_w,
                                     m.max_speed_rad_s, self.taper_rad_s)


_MAP_CACHE: dict[tuple[str, float, int], motor.MotorMap] = {}
_CACHE: dict[int, tuple[VehicleParams, Components]] = {}


def load_motor_map(path: str | os.PathLike[str]) -> motor.MotorMap:
    """Read a motor loss map, cached by path and modification time."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        raise TwinInputError(f"motor map file '{p}' does not exist (motor.map_file)") from None
    key = (str(p), st.st_mtime, st.st_size)
    if key not in _MAP_CACHE:
        _MAP_CACHE[key] = motor.MotorMap.from_csv(p)
    return _MAP_CACHE[key]


@functools.lru_cache(maxsize=32)
def model_motor_map(loss_model: MotorLossModel, grid: MotorMapGrid) -> motor.MotorMap:
    """The loss map evaluated from the loss model, once per coefficient set and grid."""
    return motor.loss_map_from_model(loss_model, grid)


def motor_loss_map(p: VehicleParams) -> motor.MotorMap:
    """The drive's loss map: the map file (`motor.loss_source: map`) or the loss model on the map grid."""
    if p.motor.loss_source == "model":
        return model_motor_map(p.motor.loss_model, p.motor.map_grid)
    path = p.motor_map_path
    if not path.is_file():
        raise TwinInputError(
            f"motor map file '{p.motor.map_file}' (motor.map_file) does not exist: looked for '{path}' (relative to "
            f"the parameter file's folder '{Path(p.base_dir).resolve()}'); put the map beside the parameter file "
            "(`twin examples` copies both), make it with models/van/make_motor_map.py, or pass "
            f"{param('overrides')} motor.loss_source=model")
    return load_motor_map(path)


def build_components(p: VehicleParams) -> Components:
    """Build (or fetch from the cache) the component models of a parameter set."""
    hit = _CACHE.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    comps = Components(
        params=p,
        road=road_load.road_load_coefficients(p),
        inertias=vehicle.rotating_inertias(p),
        ratios=driveline.overall_ratios(p),
        eta=driveline.efficiency(p),
        motor_map=motor_loss_map(p),
        battery=battery.tremblay_params(p.battery),
        schedule=gears.ShiftSchedule(upshift_kph=p.gears.upshift_kph, downshift_kph=p.gears.downshift_kph,
                                     standstill_kph=p.gears.standstill_kph),
    )
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[id(p)] = (p, comps)
    return comps
