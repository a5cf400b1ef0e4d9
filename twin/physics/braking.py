"""Brake blending: how much of a braking demand goes to regeneration and how much to friction brakes.

Series blending: the share `regen_share` of the wheel braking torque is offered to the motor, faded out
linearly between `regen_fade_start_kph` and `regen_fade_end_kph` (an induction machine cannot brake the
van to a stop); the motor's generating envelope and the battery's charge acceptance limit it further
(applied by the caller); the friction brakes take whatever is left. Torques at the wheel, braking < 0.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from twin.config import Braking
from twin.units import MPS_TO_KPH


def regen_fade_of(b: Braking, array: bool = True) -> Callable:
    """The fade of `regen_fade` for one brake setting, as a function of the speed alone: on floats
    (`array` False: the forward model's step loop, with the speeds taken out of km/h once) or arrays."""
    v1, v0 = b.regen_fade_start_kph / MPS_TO_KPH, b.regen_fade_end_kph / MPS_TO_KPH
    if not array:
        if v1 <= v0:
            return lambda v: float(v >= v0)
        span = v1 - v0
        return lambda v: min(1.0, max(0.0, (v - v0) / span))

    def fade(speed_mps: ArrayLike) -> np.ndarray:
        v = np.asarray(speed_mps, dtype=float)
        if v1 <= v0:
            return (v >= v0).astype(float)
        return np.minimum(np.maximum((v - v0) / (v1 - v0), 0.0), 1.0)

    return fade


def regen_fade(speed_mps: float | np.ndarray, b: Braking) -> float | np.ndarray:
    """Fraction (0..1) of the regenerative braking still available at this speed: 1 above the fade's
    start speed, 0 below its end speed, linear between (floats give a float, arrays an array)."""
    return regen_fade_of(b, array=not isinstance(speed_mps, float))(speed_mps)


def regen_offered_of(b: Braking, array: bool = True) -> Callable:
    """The fraction of a braking torque offered to regeneration at a speed, regen_share x fade, for one brake
    setting (floats or arrays, as `regen_fade_of`)."""
    fade, share = regen_fade_of(b, array), b.regen_share
    return lambda v: share * fade(v)


def regen_target_wheel_torque_nm(wheel_torque_nm: ArrayLike, speed_mps: ArrayLike, b: Braking) -> np.ndarray:
    """The part of a wheel torque that is offered to the motor: all of a driving torque, and
    regen_share x fade of a braking one (before the motor and battery limits)."""
    t = np.asarray(wheel_torque_nm, dtype=float)
    return t * np.where(t >= 0.0, 1.0, regen_offered_of(b)(speed_mps))


def friction_brake_torque_nm(wheel_torque_nm, motor_wheel_torque_nm, minimum: Callable = np.minimum):  # noqa: ANN001, ANN201
    """Friction torque at the wheel (<= 0) that makes up a braking demand the motor does not carry (floats
    with `minimum=min`, arrays with the default)."""
    return minimum(0.0, wheel_torque_nm - motor_wheel_torque_nm)
