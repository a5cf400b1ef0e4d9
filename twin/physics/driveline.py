"""Driveline: gear and final-drive ratios, speeds and torques across them, efficiency losses.

Conventions: speeds are non-negative (forward driving). The torque "at the gearbox input" T_gb is the
torque the motor-side shaft delivers into the gearbox (positive when driving the wheels). Losses act in
the direction of the power flow: when driving, the wheel receives less torque than the input sends
(T_w = T_gb i eta); when regenerating, the input receives less than the wheel sends (T_gb = T_w eta / i).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from twin.config import VehicleParams


def overall_ratios(p: VehicleParams) -> np.ndarray:
    """Motor-to-wheel ratio per gear, i = eps_g eps_d (index 0 = 1st gear)."""
    return np.asarray(p.driveline.gear_ratios, dtype=float) * p.driveline.final_drive_ratio


def efficiency(p: VehicleParams) -> float:
    """Driveline efficiency eta_t = eta_g eta_d (gearbox times final drive), the same in every gear."""
    return p.driveline.gearbox_efficiency * p.driveline.final_drive_efficiency


def motor_speed_rad_s(wheel_speed_rad_s: ArrayLike, ratio: ArrayLike) -> np.ndarray:
    """omega_m = i omega_w [rad/s]."""
    return np.asarray(wheel_speed_rad_s, dtype=float) * np.asarray(ratio, dtype=float)


def input_torque_from_wheel_nm(wheel_torque_nm: ArrayLike, ratio: ArrayLike, eta: float) -> np.ndarray:
    """Torque needed at the gearbox input for a wheel torque: T_w/(i eta) driving, T_w eta/i braking.

    Where `ratio` is 0 (disconnected) the result is 0.
    """
    t = np.asarray(wheel_torque_nm, dtype=float)
    i = np.asarray(ratio, dtype=float)
    inv_i = np.divide(1.0, i, out=np.zeros(np.broadcast_shapes(t.shape, i.shape)), where=i > 0.0)  # 0: disconnected
    inv_i *= t
    inv_i *= np.where(t >= 0.0, 1.0 / eta, eta)
    return inv_i


def wheel_torque_from_input_nm(input_torque_nm: ArrayLike, ratio: ArrayLike, eta: float) -> np.ndarray:
    """Inverse of `input_torque_from_wheel_nm`: T_gb i eta driving, T_gb i / eta braking."""
    t = np.asarray(input_torque_nm, dtype=float)
    i = np.asarray(ratio, dtype=float)
    return t * i * np.where(t >= 0.0, eta, 1.0 / eta)


def loss_torque_nm(input_torque_nm, eta: float):  # noqa: ANN001, ANN201 - float or array in, same out
    """Loss torque at the gearbox input that turns an ideal (lossless) coupling into one of efficiency eta.

    With X = T_gb the torque the motor side sends into the gearbox: L = (1 - eta) X when driving
    (X >= 0; the wheel receives eta X i) and L = (1/eta - 1)|X| when regenerating (X < 0; the input
    receives X/eta ... i.e. |X| arrives reduced by eta). L >= 0 always opposes the rotation.
    """
    if isinstance(input_torque_nm, float):
        x = input_torque_nm
        return (1.0 - eta) * x if x >= 0.0 else (1.0 / eta - 1.0) * -x
    x = np.asarray(input_torque_nm, dtype=float)
    return x * np.where(x >= 0.0, 1.0 - eta, 1.0 - 1.0 / eta)  # (1/eta - 1)|x| for x < 0


def driveline_loss_w(input_torque_nm: ArrayLike, motor_speed: ArrayLike, eta: float) -> np.ndarray:
    """Power lost in gearbox and final drive, P = L(T_gb) omega_m = T_gb omega_m - T_w omega_w >= 0 [W]."""
    return loss_torque_nm(np.asarray(input_torque_nm, dtype=float), eta) * np.asarray(motor_speed, dtype=float)


def driving_force_n(motor_torque_nm, ratio, eta: float, wheel_radius_m: float):  # noqa: ANN001, ANN201
    """Tractive force at the road from a motor torque through a gear: F = T i eta / r [N] (float or array)."""
    return motor_torque_nm * ratio * eta / wheel_radius_m
