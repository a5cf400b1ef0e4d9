"""Traction battery of the GMTA-E1: the Tremblay-Dessaint Li-ion pack model.

The van's 32 kWh Li-ion pack is described as in the study (Sec. 4.2, eq. 9 and 10), which is the
MathWorks Simulink "Battery" block model of Tremblay and Dessaint (2009). This module holds every
equation of that pack:

* :class:`TremblayParams`, :func:`tremblay_params_from_datasheet`: the internal constants
  (E0, K, A, B, Q, R, tau) and their exact 3-point fit to datasheet points.
* :func:`open_circuit_voltage_v` (the controlled voltage E of eq. 9/10),
  :func:`terminal_voltage_v` and :func:`current_from_power_a`.
* :func:`filter_alpha`, :func:`first_order_lag`, :func:`lag_step`: the low-pass filter that
  gives the filtered current i* (a vectorised exact solution of the discrete recurrence).
* :class:`BatteryState`, :func:`battery_step`: the forward (time-stepping) model, one step at a
  time on plain floats.
* :func:`simulate_power_profile`: the backward (quasi-static) model, a whole power profile (or a
  batch of them) at once, by fixed-point iteration.

Conventions (the project's):

* Current ``i`` [A] is positive when the pack **discharges** and negative when it charges.
* ``it`` [Ah] is the charge extracted since full, ``it = integral(i dt) / 3600``; it grows while
  discharging. ``SOC = 1 - it / Q`` as a fraction (1 = full, 0 = empty).
* Power [W] at the terminals ``P = V * i`` is positive when discharging.
* The filtered current ``i*`` [A] is ``i`` passed through ``1 / (1 + tau s)``; its sign selects
  the discharge equation (9) (``i* >= 0``) or the charge equation (10) (``i* < 0``).
* Time steps follow a zero-order hold: within step n the state (it_n, i*_n) is the value at the
  START of the step; E_n, the current i_n and the terminal voltage V_n = E_n - R i_n hold over
  the step, and it_{n+1} = it_n + i_n dt_n / 3600.

Pack data of the project (``models/van/params.yaml``, mapping of the paper's Table 1 per
``standards.md`` 6.3, literal reading): V_nom = 105 V, Q = 304 Ah, R = 0.07 ohm, i_n = 160 A,
[V_exp, Q_exp] = [106 V, 260 Ah], V_full = 122.2 V and Q_nom = 275 Ah (both assumed),
tau = 10 s. They are available as :data:`GMTA_E1_DATASHEET` and :data:`GMTA_E1_LIMITS`.

Only numpy and the standard library are imported (no MuJoCo, no pandas).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import MappingProxyType
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from twin.errors import TwinInputError

__all__ = [
    "GMTA_E1_DATASHEET",
    "GMTA_E1_LIMITS",
    "BatteryLimits",
    "BatteryState",
    "StepFlags",
    "TremblayParams",
    "battery_step",
    "current_from_power_a",
    "filter_alpha",
    "first_order_lag",
    "gmta_e1_params",
    "lag_step",
    "open_circuit_voltage_v",
    "simulate_power_profile",
    "state_of_charge",
    "terminal_voltage_v",
    "tremblay_params_from_datasheet",
]

SECONDS_PER_HOUR = 3600.0
"""Seconds per hour: ``it [Ah] = integral(i [A] dt [s]) / 3600``."""

CHARGE_SHIFT_FRACTION = 0.1
"""The ``0.1 Q`` shift of eq. (10) that keeps the charge polarisation term finite at full charge."""

_CHARGE_DENOMINATOR_FLOOR_FRACTION = 1.0e-3
"""Floor of ``it + 0.1 Q`` in eq. (10), as a fraction of Q (only reached when SOC > 1.099)."""

_MIN = np.minimum.reduce
_MAX = np.maximum.reduce

_LAG_LOG_SPAN = 200.0
"""Largest decay exponent sum(dt/tau) inside one block of :func:`first_order_lag`.

The block weights reach e^200 = 7e86 (inputs up to ~1e220 stay finite); the relative rounding
error of the weights' ratio e^-(Lambda_m - Lambda_k) is about 2 eps 200 = 1e-13."""

GMTA_E1_DATASHEET: Mapping[str, float] = MappingProxyType(
    {
        "v_full_v": 122.2,
        "v_exp_v": 106.0,
        "v_nom_v": 105.0,
        "q_ah": 304.0,
        "q_nom_ah": 275.0,
        "q_exp_ah": 260.0,
        "r_ohm": 0.07,
        "i_nom_a": 160.0,
        "tau_s": 10.0,
    }
)
"""Datasheet points of the GMTA-E1 pack, keyword arguments of :func:`tremblay_params_from_datasheet`.

V_full = 122.2 V (1.164 V_nom, the ratio of the Simulink Li-ion example) and Q_nom = 275 Ah are
the project's assumptions; the rest is the paper's Table 1 (tau from Sec. 4.2)."""


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def _require_finite(where: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise TwinInputError(f"{where}: {name} must be finite, got {value!r}")


@dataclass(frozen=True, slots=True)
class TremblayParams:
    """Internal constants of the Tremblay-Dessaint Li-ion model (eq. 9 and 10 of the study).

    These are the constants that appear in the equations, not the datasheet points; build them
    with :func:`tremblay_params_from_datasheet`. Note that the study calls the datasheet's
    nominal voltage "E0" and the exponential-zone points "alpha" / "beta"; here ``e0_v`` is the
    equations' constant voltage (about 118 V for the van, not 105 V), ``a_v`` the exponential
    amplitude A (the study's alpha in eq. 9/10) and ``b_per_ah`` its inverse capacity B (beta).

    Attributes:
        e0_v: Battery constant voltage E0 [V].
        k_v_per_ah: Polarisation constant K [V/Ah]; multiplied by ``i*`` it also acts as a
            polarisation resistance [ohm].
        a_v: Exponential-zone amplitude A [V], >= 0.
        b_per_ah: Exponential-zone inverse capacity B [1/Ah], >= 0.
        q_ah: Maximum capacity Q [Ah], > 0.
        r_ohm: Internal (ohmic) resistance R [ohm], > 0.
        tau_s: Response time tau of the filtered current i* [s], >= 0 (0: no filter).
    """

    e0_v: float
    k_v_per_ah: float
    a_v: float
    b_per_ah: float
    q_ah: float
    r_ohm: float
    tau_s: float

    def __post_init__(self) -> None:
        _require_finite(
            "TremblayParams",
            e0_v=self.e0_v,
            k_v_per_ah=self.k_v_per_ah,
            a_v=self.a_v,
            b_per_ah=self.b_per_ah,
            q_ah=self.q_ah,
            r_ohm=self.r_ohm,
            tau_s=self.tau_s,
        )
        if self.q_ah <= 0.0:
            raise TwinInputError(f"TremblayParams: q_ah must be positive, got {self.q_ah!r}")
        if self.r_ohm <= 0.0:
            raise TwinInputError(f"TremblayParams: r_ohm must be positive, got {self.r_ohm!r}")
        if self.tau_s < 0.0:
            raise TwinInputError(f"TremblayParams: tau_s must be >= 0, got {self.tau_s!r}")
        if self.k_v_per_ah < 0.0 or self.a_v < 0.0 or self.b_per_ah < 0.0:
            raise TwinInputError(
                "TremblayParams: k_v_per_ah, a_v and b_per_ah must be >= 0, got "
                f"{self.k_v_per_ah!r} / {self.a_v!r} / {self.b_per_ah!r}"
            )


def tremblay_params_from_datasheet(
    v_full_v: float,
    v_exp_v: float,
    v_nom_v: float,
    q_ah: float,
    q_nom_ah: float,
    q_exp_ah: float,
    r_ohm: float,
    i_nom_a: float,
    tau_s: float,
) -> TremblayParams:
    """Fit E0, K and A exactly to three points of a nominal-current discharge curve.

    With the filtered current settled at the nominal current (``i* = i = i_n``), the discharge
    equation (9) and ``V = E - R i`` give the terminal voltage of the datasheet curve::

        V(it) = E0 - R i_n - K Q / (Q - it) * (it + i_n) + A exp(-B it),    B = 3 / Q_exp

    (``B = 3 / Q_exp`` makes the exponential term decay to e^-3 = 5 % at the end of the
    exponential zone.) Requiring the curve to pass through ``(0, V_full)``, ``(Q_exp, V_exp)``
    and ``(Q_nom, V_nom)`` gives three equations that are linear in (E0, K, A)::

        E0 - K g_j + A h_j = V_j + R i_n,   g_j = Q (it_j + i_n) / (Q - it_j),  h_j = exp(-B it_j)

    Subtracting the first equation from the other two eliminates E0 and leaves a 2 x 2 system
    for K and A, solved here by Cramer's rule (``standards.md`` 6.2, "exact" solve).

    Check values (``standards.md`` 6.2/6.3): the GMTA-E1 pack (122.2, 106, 105, 304, 275, 260,
    0.07, 160) gives E0 = 117.96 V, K = 5.29e-4 V/Ah, A = 15.52 V, B = 0.01154 1/Ah; the
    MathWorks A123 cell (3.7, 3.4, 3.22, 2.3, 2.07, 0.23, 0.01, 2.3) gives E0 = 3.419 V,
    K = 0.00402 V/Ah, A = 0.314 V.

    Args:
        v_full_v: Fully-charged voltage V_full [V] (terminal voltage at it = 0).
        v_exp_v: Voltage at the end of the exponential zone V_exp [V].
        v_nom_v: Nominal voltage V_nom [V] (end of the nominal zone).
        q_ah: Maximum capacity Q [Ah].
        q_nom_ah: Extracted charge at the end of the nominal zone Q_nom [Ah].
        q_exp_ah: Extracted charge at the end of the exponential zone Q_exp [Ah].
        r_ohm: Internal resistance R [ohm], > 0.
        i_nom_a: Nominal discharge current i_n of the curve [A], > 0.
        tau_s: Response time of the filtered current [s], >= 0 (stored, not fitted).

    Returns:
        The model constants.

    Raises:
        TwinInputError: Unless ``0 < Q_exp < Q_nom < Q``, ``V_full > V_exp > V_nom > 0``,
            ``R > 0``, ``i_n > 0`` and ``tau >= 0`` (all finite); or if the fit gives
            ``K <= 0`` or ``A < 0`` (points that no Tremblay curve passes through).
    """
    where = "tremblay_params_from_datasheet"
    _require_finite(
        where,
        v_full_v=v_full_v,
        v_exp_v=v_exp_v,
        v_nom_v=v_nom_v,
        q_ah=q_ah,
        q_nom_ah=q_nom_ah,
        q_exp_ah=q_exp_ah,
        r_ohm=r_ohm,
        i_nom_a=i_nom_a,
        tau_s=tau_s,
    )
    if not 0.0 < q_exp_ah < q_nom_ah < q_ah:
        raise TwinInputError(
            f"{where}: need 0 < q_exp_ah < q_nom_ah < q_ah, got "
            f"{q_exp_ah!r} / {q_nom_ah!r} / {q_ah!r} Ah"
        )
    if not v_full_v > v_exp_v > v_nom_v > 0.0:
        raise TwinInputError(
            f"{where}: need v_full_v > v_exp_v > v_nom_v > 0, got "
            f"{v_full_v!r} / {v_exp_v!r} / {v_nom_v!r} V"
        )
    if r_ohm <= 0.0:
        raise TwinInputError(f"{where}: r_ohm must be positive, got {r_ohm!r}")
    if i_nom_a <= 0.0:
        raise TwinInputError(f"{where}: i_nom_a must be positive, got {i_nom_a!r}")
    if tau_s < 0.0:
        raise TwinInputError(f"{where}: tau_s must be >= 0, got {tau_s!r}")

    b_per_ah = 3.0 / q_exp_ah
    points = ((0.0, v_full_v), (q_exp_ah, v_exp_v), (q_nom_ah, v_nom_v))
    g = [q_ah * (it + i_nom_a) / (q_ah - it) for it, _ in points]
    h = [math.exp(-b_per_ah * it) for it, _ in points]
    y = [v + r_ohm * i_nom_a for _, v in points]
    # -K (g_j - g_0) + A (h_j - h_0) = y_j - y_0, j = 1, 2
    m11, m12, r1 = -(g[1] - g[0]), h[1] - h[0], y[1] - y[0]
    m21, m22, r2 = -(g[2] - g[0]), h[2] - h[0], y[2] - y[0]
    det = m11 * m22 - m12 * m21
    if det == 0.0 or not math.isfinite(det):
        raise TwinInputError(f"{where}: the three datasheet points give a singular system")
    k_v_per_ah = (r1 * m22 - m12 * r2) / det
    a_v = (m11 * r2 - r1 * m21) / det
    e0_v = y[0] + k_v_per_ah * g[0] - a_v * h[0]
    if not k_v_per_ah > 0.0:
        raise TwinInputError(
            f"{where}: the points give a polarisation constant K = {k_v_per_ah:.4g} V/Ah <= 0: "
            "the drop from v_exp_v to v_nom_v is smaller than the decay of the exponential term "
            "between q_exp_ah and q_nom_ah (check v_nom_v and q_nom_ah)"
        )
    if a_v < 0.0:
        raise TwinInputError(
            f"{where}: the points give an exponential amplitude A = {a_v:.4g} V < 0: the drop "
            "from v_full_v to v_exp_v is smaller than the polarisation term alone gives "
            "(check v_full_v, v_exp_v and q_nom_ah)"
        )
    return TremblayParams(
        e0_v=e0_v,
        k_v_per_ah=k_v_per_ah,
        a_v=a_v,
        b_per_ah=b_per_ah,
        q_ah=q_ah,
        r_ohm=r_ohm,
        tau_s=tau_s,
    )


def gmta_e1_params() -> TremblayParams:
    """Model constants of the GMTA-E1 pack, fitted to :data:`GMTA_E1_DATASHEET`.

    Returns:
        E0 = 117.96 V, K = 5.290e-4 V/Ah, A = 15.52 V, B = 0.011538 1/Ah, Q = 304 Ah,
        R = 0.07 ohm, tau = 10 s.
    """
    return tremblay_params_from_datasheet(**GMTA_E1_DATASHEET)


@dataclass(frozen=True, slots=True)
class BatteryLimits:
    """Operating limits of the pack, applied by :func:`battery_step` and :func:`simulate_power_profile`.

    The defaults are the project's choices for the GMTA-E1 (``models/van/params.yaml``).

    Note: with the GMTA-E1 constants the rest voltage at SOC = 1 is E0 + A = 133.5 V, above
    ``v_max_v`` = 130 V, so the over-voltage limit refuses every charge current until E has
    fallen below 130 V (SOC below about 0.93).

    Attributes:
        v_min_v: Cut-off (minimum) terminal voltage [V]; the discharge current is reduced so
            that ``V >= v_min_v`` (never below zero current).
        v_max_v: Maximum terminal voltage [V]; the charge current is reduced so that
            ``V <= v_max_v`` (never above zero current).
        i_discharge_max_a: Largest discharge current [A], > 0.
        i_charge_max_a: Largest charge-current magnitude [A], > 0.
        soc_max: Charging stops at this SOC [-].
        soc_min: Discharging stops at this SOC [-].
    """

    v_min_v: float = 90.0
    v_max_v: float = 130.0
    i_discharge_max_a: float = 350.0
    i_charge_max_a: float = 200.0
    soc_max: float = 1.0
    soc_min: float = 0.0

    def __post_init__(self) -> None:
        _require_finite(
            "BatteryLimits",
            v_min_v=self.v_min_v,
            v_max_v=self.v_max_v,
            i_discharge_max_a=self.i_discharge_max_a,
            i_charge_max_a=self.i_charge_max_a,
            soc_max=self.soc_max,
            soc_min=self.soc_min,
        )
        if not 0.0 <= self.v_min_v < self.v_max_v:
            raise TwinInputError(
                f"BatteryLimits: need 0 <= v_min_v < v_max_v, got {self.v_min_v!r} / {self.v_max_v!r}"
            )
        if self.i_discharge_max_a <= 0.0 or self.i_charge_max_a <= 0.0:
            raise TwinInputError(
                "BatteryLimits: i_discharge_max_a and i_charge_max_a must be positive, got "
                f"{self.i_discharge_max_a!r} / {self.i_charge_max_a!r}"
            )
        if not 0.0 <= self.soc_min < self.soc_max <= 1.0:
            raise TwinInputError(
                f"BatteryLimits: need 0 <= soc_min < soc_max <= 1, got {self.soc_min!r} / {self.soc_max!r}"
            )


GMTA_E1_LIMITS = BatteryLimits()
"""The project's limits of the GMTA-E1 pack: 90-130 V, 350 A discharge, 200 A charge, SOC 0-1."""


def state_of_charge(it_ah: np.ndarray | float, q_ah: float) -> np.ndarray | float:
    """State of charge ``SOC = 1 - it / Q`` [-] (1 = full) from the extracted charge ``it`` [Ah]."""
    soc = 1.0 - np.asarray(it_ah, dtype=float) / q_ah
    return soc if soc.ndim else float(soc)


# --------------------------------------------------------------------------------------------
# Voltage and current
# --------------------------------------------------------------------------------------------


def _ocv_array(it: np.ndarray, i_filt: np.ndarray, p: TremblayParams) -> np.ndarray:
    """Eq. (9)/(10) on float arrays (broadcast), with the depleted-pack guard; see the public wrapper."""
    q = p.q_ah
    kq = p.k_v_per_ah * q
    depleted = it >= q
    any_depleted = bool(depleted.any())
    remaining_ah = q - it
    if any_depleted:
        remaining_ah = np.where(depleted, q, remaining_ah)
    charging = i_filt < 0.0
    if charging.any():
        charge_den_ah = np.maximum(it + CHARGE_SHIFT_FRACTION * q, _CHARGE_DENOMINATOR_FLOOR_FRACTION * q)
        polar_den_ah = np.where(charging, charge_den_ah, remaining_ah)
    else:
        polar_den_ah = remaining_ah
    e = p.e0_v + p.a_v * np.exp(-p.b_per_ah * it) - kq * (it / remaining_ah + i_filt / polar_den_ah)
    np.maximum(e, 0.0, out=e)
    if any_depleted:
        e[np.broadcast_to(depleted, e.shape)] = 0.0
    return e


def open_circuit_voltage_v(
    it_ah: np.ndarray | float, i_filt_a: np.ndarray | float, p: TremblayParams
) -> np.ndarray | float:
    """Controlled voltage source E of the Tremblay-Dessaint model (study eq. 9 and 10).

    Discharge, ``i* >= 0`` (eq. 9)::

        E = E0 - K Q / (Q - it) * i* - K Q / (Q - it) * it + A exp(-B it)

    Charge, ``i* < 0`` (eq. 10)::

        E = E0 - K Q / (it + 0.1 Q) * i* - K Q / (Q - it) * it + A exp(-B it)

    Both agree at ``i* = 0``, where E is the rest (open-circuit) voltage. The branch is chosen
    elementwise from the sign of ``i*``. Symbols: E0 [V], K [V/Ah], Q [Ah], A [V], B [1/Ah] from
    ``p``; ``it`` extracted charge [Ah]; ``i*`` filtered current [A], positive = discharge.

    Guards (outside the model's domain):

    * Depleted pack, ``it >= Q``: the equation is singular; E = 0 V is returned ("no
      electromotive force"), without dividing by zero. Close below Q the equation itself plunges
      towards minus infinity; E is floored at 0 V everywhere.
    * Over-charged pack, ``it < -0.099 Q`` (SOC > 1.099): the charge denominator ``it + 0.1 Q``
      is floored at ``0.001 Q`` so that E stays finite (and very high).

    Args:
        it_ah: Extracted charge it [Ah]; float or array.
        i_filt_a: Filtered current i* [A]; float or array (broadcast with ``it_ah``).
        p: Model constants.

    Returns:
        E [V] >= 0, broadcast shape of the inputs (a float for scalars).
    """
    it = np.asarray(it_ah, dtype=float)
    i_filt = np.asarray(i_filt_a, dtype=float)
    e = _ocv_array(np.atleast_1d(it), np.atleast_1d(i_filt), p)
    if it.ndim == 0 and i_filt.ndim == 0:
        return float(e[0])
    return e


def terminal_voltage_v(
    it_ah: np.ndarray | float,
    i_filt_a: np.ndarray | float,
    current_a: np.ndarray | float,
    p: TremblayParams,
) -> np.ndarray | float:
    """Terminal voltage ``V = E(it, i*) - R i`` [V] (E from :func:`open_circuit_voltage_v`, eq. 9/10).

    Args:
        it_ah: Extracted charge it [Ah].
        i_filt_a: Filtered current i* [A], positive = discharge.
        current_a: Instantaneous current i [A], positive = discharge.
        p: Model constants (R [ohm]).

    Returns:
        V [V], broadcast shape of the inputs (a float for scalars).
    """
    v = np.asarray(open_circuit_voltage_v(it_ah, i_filt_a, p)) - p.r_ohm * np.asarray(current_a, dtype=float)
    return v if v.ndim else float(v)


def current_from_power_a(
    power_w: np.ndarray | float, e_v: np.ndarray | float, r_ohm: float
) -> tuple[np.ndarray | float, np.ndarray | bool]:
    """Current that delivers a terminal power from a source E behind a resistance R.

    Solves ``P = (E - R i) i`` for i. Of the two roots ``(E -/+ sqrt(E^2 - 4 R P)) / (2 R)`` the
    physical one is the smaller-magnitude root (the other one dissipates most of the power in R);
    it is evaluated in the cancellation-free form::

        i = 2 P / (E + sqrt(E^2 - 4 R P))

    which is valid for discharge (P > 0, i > 0) and charge (P < 0, i < 0) alike. Where
    ``E^2 < 4 R P`` no current can deliver P (P exceeds the maximum power E^2 / (4 R)); there
    the maximum-power current ``i = E / (2 R)`` is returned and ``feasible`` is False.

    Args:
        power_w: Terminal power P [W], positive = discharge.
        e_v: Source voltage E [V] (>= 0).
        r_ohm: Internal resistance R [ohm], >= 0 (R = 0 gives i = P / E).

    Returns:
        ``(current_a, feasible)``: current i [A] (positive = discharge) and a boolean, with the
        broadcast shape of the inputs (a float and a bool for scalars). With E = 0 (a
        depleted pack) a discharge request is infeasible and gives 0 A.
    """
    p_w = np.asarray(power_w, dtype=float)
    e = np.asarray(e_v, dtype=float)
    disc = e * e - 4.0 * r_ohm * p_w
    feasible = disc >= 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        den = e + np.sqrt(np.maximum(disc, 0.0))
        current = np.where(den > 0.0, 2.0 * p_w / np.where(den > 0.0, den, 1.0), 0.0)
        if not feasible.all():
            current = np.where(feasible, current, e / (2.0 * r_ohm) if r_ohm > 0.0 else 0.0)
    feasible = feasible & ((den > 0.0) | (p_w == 0.0))
    if current.ndim == 0:
        return float(current), bool(feasible)
    return current, feasible


# --------------------------------------------------------------------------------------------
# Low-pass filter of the current
# --------------------------------------------------------------------------------------------


def filter_alpha(dt_s: np.ndarray | float, tau_s: float) -> np.ndarray | float:
    """Gain of the exact zero-order-hold discretisation of ``1 / (1 + tau s)``.

    ``alpha = 1 - exp(-dt / tau)``, so that ``y_n = y_{n-1} + alpha (x_n - y_{n-1})`` is exact
    for an input held constant over each step. ``tau = 0`` gives ``alpha = 1`` (no filter).

    Args:
        dt_s: Step length dt [s], >= 0.
        tau_s: Time constant tau [s], >= 0.

    Returns:
        alpha [-] in [0, 1], shape of ``dt_s`` (a float for a scalar).
    """
    dt = np.asarray(dt_s, dtype=float)
    if tau_s < 0.0 or not math.isfinite(tau_s):
        raise TwinInputError(f"filter_alpha: tau_s must be >= 0 and finite, got {tau_s!r}")
    if tau_s == 0.0:
        alpha = np.ones_like(dt)
    else:
        alpha = -np.expm1(-dt / tau_s)
    return alpha if alpha.ndim else float(alpha)


def lag_step(y: float, x: float, alpha: float) -> float:
    """One step of the discrete first-order lag: ``y_new = y + alpha (x - y)``.

    Args:
        y: Previous output (e.g. filtered current i* [A]).
        x: Input over the step (e.g. current i [A]).
        alpha: Gain from :func:`filter_alpha`.

    Returns:
        The new output, same unit as ``y``.
    """
    return y + alpha * (x - y)


@functools.lru_cache(maxsize=64)
def _lag_weights_constant(c: float, block_len: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Block weights (up, down, e^-c) of :func:`_lag_into` for a constant ``c = dt / tau``.

    Cached; the arrays are read-only.
    """
    rel = c * np.arange(block_len, dtype=float)  # Lambda_m - Lambda_0 = m c
    up = -math.expm1(-c) * np.exp(rel)  # alpha e^(Lambda_k - Lambda_0)
    down = np.exp(-rel)  # e^-(Lambda_m - Lambda_0)
    for arr in (up, down):
        arr.flags.writeable = False
    return up, down, math.exp(-c)


def _lag_into(
    x: np.ndarray,
    c: float | np.ndarray,
    start: np.ndarray,
    out: np.ndarray,
    scratch: np.ndarray | None = None,
) -> None:
    """Kernel of :func:`first_order_lag` on validated 2-D input, writing into ``out``.

    Args:
        x: Input, shape (n_rows, n), float64.
        c: ``dt / tau`` >= 0: a float, or an array of shape (n,).
        start: Output before the first sample, shape (n_rows,).
        out: Result, shape (n_rows, n); each row contiguous (it may be a view of a wider buffer).
        scratch: Optional C-contiguous work array of shape (n_rows, n).
    """
    n_rows, n = x.shape
    if isinstance(c, float):
        c_max = c
    else:
        c_max = float(c.max())
    if c_max * (n - 1) <= _LAG_LOG_SPAN:
        block_len = n
    else:
        block_len = 1 + int(_LAG_LOG_SPAN // c_max)
    n_blocks = -(-n // block_len)
    block_len = -(-n // n_blocks)  # even out the blocks (fewest padded samples)
    pad = n_blocks * block_len - n
    if isinstance(c, float):
        up, down, a_first = _lag_weights_constant(c, block_len)
        a_list = [a_first] * n_blocks
        down_last = [float(down[-1])] * n_blocks
    else:
        cb = c if pad == 0 else np.concatenate([c, np.zeros(pad)])
        cb = cb.reshape(n_blocks, block_len)
        rel = np.cumsum(cb, axis=-1)
        rel -= cb[:, :1]  # Lambda_m - Lambda_0 inside each block
        up = -np.expm1(-cb)
        up *= np.exp(rel)
        down = np.exp(-rel)
        a_list = np.exp(-cb[:, 0]).tolist()  # e^-Lambda_0 of each block
        down_last = down[:, -1].tolist()

    # y_m = e^-(Lambda_m - Lambda_0) (S_m + e^-Lambda_0 y_start),
    # S_m = sum_{k<=m} alpha_k x_k e^(Lambda_k - Lambda_0)
    xb = x if pad == 0 else np.concatenate([x, np.zeros((n_rows, pad))], axis=-1)
    xb = xb.reshape(n_rows, n_blocks, block_len)
    if scratch is not None and pad == 0:
        s_cum = np.multiply(xb, up, out=scratch.reshape(n_rows, n_blocks, block_len))
    else:
        s_cum = np.multiply(xb, up)
    np.add.accumulate(s_cum, axis=-1, out=s_cum)
    if n_blocks == 1:
        s_cum += (a_list[0] * start)[:, None, None]
    elif n_rows == 1:
        s_end = s_cum[0, :, -1].tolist()
        y_start = float(start[0])
        offsets = [0.0] * n_blocks
        for b in range(n_blocks):
            offsets[b] = a_list[b] * y_start
            y_start = down_last[b] * (s_end[b] + offsets[b])
        s_cum += np.array(offsets)[None, :, None]
    else:
        s_end = s_cum[:, :, -1]
        offsets_arr = np.empty((n_rows, n_blocks))
        y_start_arr = start
        for b in range(n_blocks):
            offsets_arr[:, b] = a_list[b] * y_start_arr
            y_start_arr = down_last[b] * (s_end[:, b] + offsets_arr[:, b])
        s_cum += offsets_arr[:, :, None]
    target = out.reshape(n_rows, n_blocks, block_len) if pad == 0 else None
    if target is not None and np.may_share_memory(target, out):
        np.multiply(s_cum, down, out=target)
    else:
        s_cum *= down
        out[...] = s_cum.reshape(n_rows, n_blocks * block_len)[:, :n]


def first_order_lag(
    x: np.ndarray,
    dt_s: np.ndarray | float,
    tau_s: float,
    y0: np.ndarray | float = 0.0,
) -> np.ndarray:
    """First-order lag ``1 / (1 + tau s)`` of sampled signals, without a loop over samples.

    Computes the recurrence ``y_n = y_{n-1} + alpha_n (x_n - y_{n-1})`` with
    ``alpha_n = 1 - exp(-dt_n / tau)`` and ``y_{-1} = y0`` along the LAST axis of ``x``, i.e. the
    exact zero-order-hold response: ``y_n`` is the output at the end of step n.

    Method: with ``Lambda_m = sum_{j<=m} dt_j / tau`` counted from the start of a block, the
    solution is ``y_m = e^-Lambda_m y_start + sum_{k<=m} alpha_k x_k e^-(Lambda_m - Lambda_k)``:
    a cumulative sum of ``alpha_k x_k e^(Lambda_k - Lambda_0)`` scaled back by
    ``e^-(Lambda_m - Lambda_0)``. The samples are cut into equal blocks in which
    ``Lambda_m - Lambda_0`` stays below 200 (weights up to e^200 = 7e86, relative error about
    1e-13; inputs must stay below ~1e220 in magnitude), all blocks are solved at once from a
    zero start, and the start values are then carried across the (few) blocks by a short loop
    over blocks. For dt = 1 s and tau = 10 s an 1800-sample profile is a single block; 18 000
    samples (dt = 0.1 s... 1 s) are a few blocks.

    Args:
        x: Input signal(s), shape (..., n_samples), e.g. (n_runs, n_samples).
        dt_s: Step length(s) [s] >= 0: a scalar, or an array of shape (n_samples,).
        tau_s: Time constant tau [s], >= 0 (0: ``y = x``).
        y0: Output before the first sample, scalar or shape ``x.shape[:-1]``.

    Returns:
        y, same shape as ``x``, float64.

    Raises:
        TwinInputError: If ``x`` is a scalar, ``tau_s`` is negative, or ``dt_s`` has a negative
            or non-finite step or the wrong length.
    """
    xs = np.asarray(x, dtype=float)
    if xs.ndim == 0:
        raise TwinInputError("first_order_lag: x must have at least one (time) axis")
    if not (math.isfinite(tau_s) and tau_s >= 0.0):
        raise TwinInputError(f"first_order_lag: tau_s must be >= 0 and finite, got {tau_s!r}")
    n = xs.shape[-1]
    lead = xs.shape[:-1]
    dt = np.asarray(dt_s, dtype=float)
    if dt.ndim > 1 or (dt.ndim == 1 and dt.shape[0] != n):
        raise TwinInputError(f"first_order_lag: dt_s must be a scalar or have shape ({n},), got {dt.shape}")
    if not np.all(np.isfinite(dt)) or np.any(dt < 0.0):
        raise TwinInputError("first_order_lag: dt_s must be finite and >= 0")
    if tau_s == 0.0 or n == 0:
        return xs.copy()
    c: float | np.ndarray = float(dt) / tau_s if dt.ndim == 0 else dt / tau_s
    x2 = np.ascontiguousarray(xs.reshape(-1, n))
    start = np.broadcast_to(np.asarray(y0, dtype=float), lead).reshape(-1)
    out = np.empty_like(x2)
    _lag_into(x2, c, start, out)
    return out.reshape(xs.shape)


# --------------------------------------------------------------------------------------------
# Forward (time-stepping) model
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class BatteryState:
    """Mutable state of the pack for :func:`battery_step`.

    Attributes:
        it_ah: Extracted charge it [Ah] (0 = full; SOC = 1 - it / Q).
        i_filt_a: Filtered current i* [A], positive = discharge.
    """

    it_ah: float = 0.0
    i_filt_a: float = 0.0

    @classmethod
    def from_soc(cls, soc: float, p: TremblayParams, i_filt_a: float = 0.0) -> BatteryState:
        """State at a given SOC [-] (``it = (1 - SOC) Q``) and filtered current [A]."""
        return cls(it_ah=(1.0 - soc) * p.q_ah, i_filt_a=i_filt_a)


class StepFlags(NamedTuple):
    """Which limits bound in one :func:`battery_step` (all False in normal operation).

    Attributes:
        feasible: The requested power was at most the maximum power E^2 / (4 R).
        over_current: The current was clamped to ``i_discharge_max_a`` / ``-i_charge_max_a``.
        under_voltage: The discharge current was reduced to keep ``V >= v_min_v``.
        over_voltage: The charge current was reduced to keep ``V <= v_max_v``.
        soc_limit: The current was reduced to stay within [soc_min, soc_max].
    """

    feasible: bool
    over_current: bool
    under_voltage: bool
    over_voltage: bool
    soc_limit: bool


def _ocv_scalar(it: float, i_filt: float, p: TremblayParams) -> float:
    """Eq. (9)/(10) on floats with the guards of :func:`open_circuit_voltage_v`."""
    q = p.q_ah
    if it >= q:
        return 0.0
    kq = p.k_v_per_ah * q
    remaining = q - it
    if i_filt < 0.0:
        polar_den = max(it + CHARGE_SHIFT_FRACTION * q, _CHARGE_DENOMINATOR_FLOOR_FRACTION * q)
    else:
        polar_den = remaining
    e = p.e0_v + p.a_v * math.exp(-p.b_per_ah * it) - kq * (it / remaining + i_filt / polar_den)
    return e if e > 0.0 else 0.0


def battery_step(
    state: BatteryState,
    power_w: float,
    dt_s: float,
    p: TremblayParams,
    limits: BatteryLimits,
) -> tuple[float, float, float, float, StepFlags]:
    """Advance the pack by one step of a requested terminal power (forward model).

    Order within the step (zero-order hold; plain floats and :mod:`math` for speed):

    1. ``E`` from the state at the start of the step, eq. (9) if ``i* >= 0`` else eq. (10)
       (:func:`open_circuit_voltage_v`).
    2. Current from power, ``i = 2 P / (E + sqrt(E^2 - 4 R P))`` (:func:`current_from_power_a`);
       ``E / (2 R)`` where P exceeds the maximum power.
    3. Limits, each only reducing the current's magnitude (never reversing it):
       ``-i_charge_max <= i <= i_discharge_max``; discharge ``i <= (E - v_min) / R``; charge
       ``i >= (E - v_max) / R``; and ``it + i dt / 3600`` kept in
       ``[(1 - soc_max) Q, (1 - soc_min) Q]``.
    4. ``it += i dt / 3600`` and ``i* += alpha (i - i*)`` with ``alpha = 1 - exp(-dt / tau)``.

    The accepted terminal power is ``V i``; when a limit bound it differs from ``power_w`` and
    the caller supplies the rest (friction brakes when charging).

    Args:
        state: Pack state, updated in place.
        power_w: Requested terminal power P [W], positive = discharge.
        dt_s: Step length [s], > 0.
        p: Model constants.
        limits: Operating limits.

    Returns:
        ``(current_a, terminal_voltage_v, e_v, loss_w, flags)``: the current i [A] (positive =
        discharge) and the terminal voltage ``V = E - R i`` [V] over the step, the source voltage
        E [V], the ohmic loss ``R i^2`` [W] and the :class:`StepFlags`.
    """
    r = p.r_ohm
    it = state.it_ah
    i_filt = state.i_filt_a
    e = _ocv_scalar(it, i_filt, p)

    disc = e * e - 4.0 * r * power_w
    if disc >= 0.0:
        den = e + math.sqrt(disc)
        feasible = den > 0.0 or power_w == 0.0
        i = 2.0 * power_w / den if den > 0.0 else 0.0
    else:
        feasible = False
        i = e / (2.0 * r)

    over_current = under_voltage = over_voltage = soc_limit = False
    if i > limits.i_discharge_max_a:
        i = limits.i_discharge_max_a
        over_current = True
    elif i < -limits.i_charge_max_a:
        i = -limits.i_charge_max_a
        over_current = True
    if i > 0.0:
        i_cap = (e - limits.v_min_v) / r
        if i > i_cap:
            i = i_cap if i_cap > 0.0 else 0.0
            under_voltage = True
    elif i < 0.0:
        i_cap = (e - limits.v_max_v) / r
        if i < i_cap:
            i = i_cap if i_cap < 0.0 else 0.0
            over_voltage = True

    h = dt_s / SECONDS_PER_HOUR
    it_new = it + i * h
    if i < 0.0:
        it_floor = (1.0 - limits.soc_max) * p.q_ah
        if it_new < it_floor:
            i = (it_floor - it) / h if it > it_floor else 0.0
            it_new = it_floor if it > it_floor else it
            soc_limit = True
    elif i > 0.0:
        it_ceil = (1.0 - limits.soc_min) * p.q_ah
        if it_new > it_ceil:
            i = (it_ceil - it) / h if it < it_ceil else 0.0
            it_new = it_ceil if it < it_ceil else it
            soc_limit = True

    state.it_ah = it_new
    if p.tau_s > 0.0:
        state.i_filt_a = i_filt - math.expm1(-dt_s / p.tau_s) * (i - i_filt)
    else:
        state.i_filt_a = i
    return (
        i,
        e - r * i,
        e,
        r * i * i,
        StepFlags(feasible, over_current, under_voltage, over_voltage, soc_limit),
    )


# --------------------------------------------------------------------------------------------
# Backward (vectorised) model
# --------------------------------------------------------------------------------------------


def _ocv_into(
    e: np.ndarray,
    it: np.ndarray,
    i_filt: np.ndarray,
    tmp: np.ndarray,
    scratch: np.ndarray,
    p: TremblayParams,
    it_max_ah: float,
    i_filt_lo_a: float,
    i_filt_hi_a: float,
) -> float:
    """Eq. (9)/(10) into ``e`` for 2-D arrays with ``0 <= it`` (``tmp``, ``scratch``: work space).

    Uses ``i* / den = max(i*, 0) / (Q - it) + min(i*, 0) / (it + 0.1 Q)``, which selects the
    branch of eq. (9)/(10) without a mask. Depleted samples (``it >= Q``) go through the guarded
    :func:`_ocv_array`.

    Args:
        e: Output E [V].
        it: Extracted charge [Ah], >= 0.
        i_filt: Filtered current [A].
        tmp: Work array.
        scratch: Work array.
        p: Model constants.
        it_max_ah: Upper bound of ``it``.
        i_filt_lo_a: Lower bound of ``i_filt`` (>= 0: no charging sample, eq. 10 skipped).
        i_filt_hi_a: Upper bound of ``i_filt``.

    Returns:
        A positive lower bound of E, or min(E) [V].
    """
    q = p.q_ah
    kq = p.k_v_per_ah * q
    if it_max_ah >= q:
        e[...] = _ocv_array(it, i_filt, p)
        return float(_MIN(e, axis=None))
    np.subtract(q, it, out=tmp)  # Q - it
    np.maximum(i_filt, 0.0, out=e)
    e += it
    e /= tmp  # (it + max(i*, 0)) / (Q - it)
    if i_filt_lo_a < 0.0:
        np.add(it, CHARGE_SHIFT_FRACTION * q, out=tmp)  # it >= 0 here: no floor needed
        np.minimum(i_filt, 0.0, out=scratch)
        scratch /= tmp
        e += scratch  # + min(i*, 0) / (it + 0.1 Q)
    e *= -kq
    np.multiply(it, -p.b_per_ah, out=tmp)
    np.exp(tmp, out=tmp)
    tmp *= p.a_v
    e += tmp
    e += p.e0_v
    # E >= E0 - K Q (it_max + max(i*_max, 0)) / (Q - it_max): the other terms are >= 0.
    e_lower = p.e0_v - kq * (it_max_ah + max(i_filt_hi_a, 0.0)) / (q - it_max_ah)
    if e_lower > 0.0:
        return e_lower
    e_min = float(_MIN(e, axis=None))
    if e_min < 0.0:
        np.maximum(e, 0.0, out=e)
        e_min = 0.0
    return e_min


def _soc_clamp_sequential(
    current_a: np.ndarray, h_h: np.ndarray, it0_ah: np.ndarray, it_floor_ah: float, it_ceil_ah: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both SOC limits by a loop over samples, exactly as in :func:`battery_step` (rare fallback).

    Args:
        current_a: Currents after the current and voltage limits, shape (n_rows, n) [A].
        h_h: ``dt / 3600`` per sample, shape (n,) [h].
        it0_ah: Start values, shape (n_rows,) [Ah].
        it_floor_ah: Lower bound (1 - soc_max) Q [Ah].
        it_ceil_ah: Upper bound (1 - soc_min) Q [Ah].

    Returns:
        ``(it_end_ah, current_a, clamped)``: it after each sample, the accepted currents and
        where a SOC limit bound, each of shape (n_rows, n).
    """
    it_out = np.empty_like(current_a)
    i_out = np.empty_like(current_a)
    clamped = np.zeros(current_a.shape, dtype=bool)
    h_list = h_h.tolist()
    for row in range(current_a.shape[0]):
        it = float(it0_ah[row])
        its: list[float] = []
        cur: list[float] = []
        for k, (i, h) in enumerate(zip(current_a[row].tolist(), h_list)):
            it_new = it + i * h
            if i < 0.0 and it_new < it_floor_ah:
                i = (it_floor_ah - it) / h if it > it_floor_ah else 0.0
                it_new = it_floor_ah if it > it_floor_ah else it
                clamped[row, k] = True
            elif i > 0.0 and it_new > it_ceil_ah:
                i = (it_ceil_ah - it) / h if it < it_ceil_ah else 0.0
                it_new = it_ceil_ah if it < it_ceil_ah else it
                clamped[row, k] = True
            its.append(it_new)
            cur.append(i)
            it = it_new
        it_out[row] = its
        i_out[row] = cur
    return it_out, i_out, clamped


def simulate_power_profile(
    power_w: np.ndarray,
    dt_s: np.ndarray | float,
    p: TremblayParams,
    limits: BatteryLimits,
    soc0: np.ndarray | float,
    n_iter: int = 3,
    i_filt0_a: np.ndarray | float = 0.0,
) -> dict[str, np.ndarray]:
    """Battery response to whole terminal-power profiles (backward model), vectorised.

    The same model, order and limits as :func:`battery_step`, solved over whole profiles at once
    (no Python loop over samples). Because E_n depends on it_n and i*_n, which depend on the
    earlier currents, the solve is a fixed-point iteration:

    1. E from ``soc0`` and the initial filtered current ``i_filt0_a`` (0 A) on every sample;
    2. currents from power (:func:`current_from_power_a`), then the current and voltage limits;
    3. ``it`` by a cumulative sum, with the SOC limit ``soc_max`` as a running clamp (a
       Skorokhod reflection: ``it_{n+1} = max(it_n + d_n, it_floor)`` equals
       ``c_n + max(0, max_{k<=n}(it_floor - c_k))`` for the unclamped sum ``c``); where the
       reflection grows, the charge current is cut to what fills the pack exactly. Rows that
       would also pass ``soc_min`` are clamped on both sides by a loop over their samples;
    4. ``i*`` by :func:`first_order_lag`;
    5. E from the new (it, i*) and back to 2; ``n_iter`` passes of 2-4 in all.

    Convention: ``it_n`` and ``i*_n`` are the values at the START of sample n (after samples
    0..n-1); E_n, i_n and V_n hold over the sample and ``it_{n+1} = it_n + i_n dt_n / 3600``.
    This is the order of :func:`battery_step`, and the iteration converges to the step model's
    result: on an 1800 s WLTC-like profile the error in V and it is about 1e-5 after 3 passes,
    1e-7 after 4, 1e-9 after 5 (the dependence is causal, so the error falls roughly like
    (cT)^k / k!). ``it_ah``, ``soc`` and ``i_filt_a`` are computed from the returned currents
    (the Coulomb count is exact); ``e_v`` and ``voltage_v`` use the state of the previous
    iterate, which differs by about ``last_change_rel``.

    Near empty, where the cut-off voltage binds and E(it) is very steep, the iteration does not
    settle. With ``n_iter >= 3``, a row whose ``last_change_rel`` exceeds 1e-2 is finished by
    :func:`battery_step` from its first sample whose current still changed by more than 1e-6 of
    its largest current (``sequential_from`` tells where; about 3 us per sample). Long profiles
    (range tests) are best solved in segments of ~1800 s, chaining ``soc_final`` and
    ``i_filt_final_a`` into ``soc0`` and ``i_filt0_a``.

    Args:
        power_w: Requested terminal power P [W], positive = discharge; shape (n_samples,) or
            (n_runs, n_samples) (any leading shape).
        dt_s: Step length [s] > 0: scalar or an array of shape (n_samples,).
        p: Model constants.
        limits: Operating limits.
        soc0: Initial SOC [-] in [soc_min, soc_max]; scalar or shape ``power_w.shape[:-1]``.
        n_iter: Number of fixed-point passes, >= 1.
        i_filt0_a: Initial filtered current [A]; scalar or shape ``power_w.shape[:-1]``.

    Returns:
        Dict of arrays of the shape of ``power_w`` unless noted (views of one shared buffer,
        allocated at once so that large batches get huge pages):

        * ``current_a`` i [A], ``voltage_v`` V = E - R i [V], ``e_v`` E [V];
        * ``it_ah`` it at the start of each sample [Ah], ``soc`` = 1 - it_ah / Q [-];
        * ``i_filt_a`` i* at the start of each sample [A];
        * ``loss_w`` = R i^2, ``terminal_power_w`` = V i, ``internal_power_w`` = E i [W];
          ``internal_power_w`` is computed as ``terminal_power_w + loss_w``, so the energy
          identity holds bit for bit;
        * booleans ``feasible`` (P <= E^2 / 4R), ``over_current``, ``under_voltage``,
          ``over_voltage``, ``soc_limit`` (which limit bound, as in :class:`StepFlags`);
        * ``charge_accepted_fraction`` in [0, 1]: on charging requests (P < 0) the accepted
          share ``V i / P`` after all limits (soc_max, charge current, maximum voltage), exactly
          1 where no limit bound and on all samples with P >= 0. The caller sends the rest,
          ``P (1 - fraction)``, to the friction brakes;
        * shape ``power_w.shape[:-1]``: ``it_final_ah``, ``soc_final``, ``i_filt_final_a`` (the
          state after the last sample), ``last_change_rel`` (``max |i^(k) - i^(k-1)| /
          max |i^(k)|`` between the last two passes, over the part not redone sequentially;
          inf for ``n_iter = 1``) and ``sequential_from`` (int; ``n_samples`` if the whole row
          was solved by the iteration).

    Raises:
        TwinInputError: For a bad shape, a non-finite power, a step <= 0, ``n_iter < 1`` or
            ``soc0`` outside the SOC limits.
    """
    where = "simulate_power_profile"
    power_in = np.asarray(power_w, dtype=float)
    if power_in.ndim == 0:
        raise TwinInputError(f"{where}: power_w must have a time axis")
    if n_iter < 1:
        raise TwinInputError(f"{where}: n_iter must be >= 1, got {n_iter!r}")
    shape = power_in.shape
    lead = shape[:-1]
    n = shape[-1]
    if n == 0:
        raise TwinInputError(f"{where}: power_w has no samples")
    power = np.ascontiguousarray(power_in.reshape(-1, n))
    n_rows = power.shape[0]
    if not math.isfinite(float(np.add.reduce(power, axis=None))):
        raise TwinInputError(f"{where}: power_w must be finite")

    dt = np.asarray(dt_s, dtype=float)
    if dt.ndim == 0:
        dt_f = float(dt)
        if not (math.isfinite(dt_f) and dt_f > 0.0):
            raise TwinInputError(f"{where}: dt_s must be positive and finite, got {dt_f!r}")
        h: float | np.ndarray = dt_f / SECONDS_PER_HOUR
        c: float | np.ndarray = dt_f / p.tau_s if p.tau_s > 0.0 else 0.0
    else:
        if dt.shape != (n,):
            raise TwinInputError(f"{where}: dt_s must be a scalar or have shape ({n},), got {dt.shape}")
        if not (np.all(np.isfinite(dt)) and float(_MIN(dt, axis=None)) > 0.0):
            raise TwinInputError(f"{where}: dt_s must be positive and finite")
        h = dt / SECONDS_PER_HOUR
        c = dt / p.tau_s if p.tau_s > 0.0 else dt * 0.0

    q = p.q_ah
    it_floor = (1.0 - limits.soc_max) * q
    it_ceil = (1.0 - limits.soc_min) * q
    tol = 1e-12
    soc_arr = np.asarray(soc0, dtype=float)
    if soc_arr.ndim == 0:
        soc_f = float(soc_arr)
        if not limits.soc_min - tol <= soc_f <= limits.soc_max + tol:
            raise TwinInputError(
                f"{where}: soc0 = {soc_f!r} must lie in [soc_min, soc_max] = "
                f"[{limits.soc_min}, {limits.soc_max}]"
            )
        it0 = np.empty(n_rows)
        it0.fill(min(max((1.0 - soc_f) * q, it_floor), it_ceil))
    else:
        soc_rows = np.broadcast_to(soc_arr, lead).reshape(-1)
        if np.any(soc_rows > limits.soc_max + tol) or np.any(soc_rows < limits.soc_min - tol):
            raise TwinInputError(
                f"{where}: soc0 must lie in [soc_min, soc_max] = [{limits.soc_min}, {limits.soc_max}]"
            )
        it0 = np.clip((1.0 - soc_rows) * q, it_floor, it_ceil)
    ifl_arr = np.asarray(i_filt0_a, dtype=float)
    if ifl_arr.ndim == 0:
        ifl0 = np.empty(n_rows)
        ifl0.fill(float(ifl_arr))
    else:
        ifl0 = np.broadcast_to(ifl_arr, lead).reshape(-1).astype(float)

    # Outputs, carved from one allocation (large blocks get huge pages: far fewer page faults).
    # it and i* have one extra leading column, so that the start-of-sample values (it_n, i*_n)
    # and the end-of-sample values are views of the same arrays.
    size = n_rows * n
    n_out = len(_FLOAT_OUTPUTS)
    block = np.empty(n_out * size + 2 * (size + n_rows))
    out_block = block[: n_out * size].reshape(n_out, n_rows, n)
    state_block = block[n_out * size:].reshape(2, n_rows, n + 1)
    out = dict(zip(_FLOAT_OUTPUTS, out_block))
    it_buf, ifl_buf = state_block
    it_buf[:, 0] = it0
    ifl_buf[:, 0] = ifl0
    flag_block = np.zeros((len(_FLAG_NAMES), n_rows, n), dtype=bool)
    flags = dict(zip(_FLAG_NAMES, flag_block))
    change = np.empty(n_rows)
    tail_start = np.empty(n_rows, dtype=np.int64)
    tail_start.fill(n)

    # Rows are solved in chunks whose working set stays in the CPU cache.
    chunk = max(1, _CHUNK_SAMPLES // n)
    work = np.empty((4, min(chunk, n_rows), n))
    if n_rows <= chunk:
        _solve_rows(power, h, c, p, limits, n_iter, it_buf, ifl_buf, out, flags, change, tail_start, work)
    else:
        for lo in range(0, n_rows, chunk):
            hi = min(lo + chunk, n_rows)
            _solve_rows(
                power[lo:hi], h, c, p, limits, n_iter, it_buf[lo:hi], ifl_buf[lo:hi],
                {k: v[lo:hi] for k, v in out.items()}, {k: v[lo:hi] for k, v in flags.items()},
                change[lo:hi], tail_start[lo:hi], work[:, : hi - lo],
            )

    if len(shape) == 1:  # one profile: row 0 of every 2-D view
        result = dict(zip(_FLOAT_OUTPUTS, out_block[:, 0]))
        result["it_ah"] = it_buf[0, :-1]
        result["i_filt_a"] = ifl_buf[0, :-1]
        result.update(zip(_FLAG_NAMES, flag_block[:, 0]))
    else:
        result = out
        result["it_ah"] = it_buf[:, :-1]
        result["i_filt_a"] = ifl_buf[:, :-1]
        result.update(flags)
        if len(shape) != 2:
            for k, v in result.items():
                result[k] = v.reshape(shape)
    it_final = it_buf[:, -1].copy()
    result["it_final_ah"] = it_final.reshape(lead)
    result["soc_final"] = (1.0 - it_final / q).reshape(lead)
    result["i_filt_final_a"] = ifl_buf[:, -1].reshape(lead).copy()
    result["last_change_rel"] = change.reshape(lead)
    result["sequential_from"] = tail_start.reshape(lead)
    return result


_SEQUENTIAL_TRIGGER = 1.0e-2
"""``last_change_rel`` above which a row is finished by the step model (n_iter >= 3 only).

On WLTC-like profiles the third iterate changes by 2e-4 to 6e-3; rows that run into the cut-off
voltage near empty (where E(it) is too steep for the iteration) change by 1e-2 and more."""

_SEQUENTIAL_PREFIX_TOL = 1.0e-6
"""The step model takes over from the first sample whose current changed by more than this
fraction of the row's largest current in the last iteration."""

_FLOAT_OUTPUTS = (
    "current_a", "voltage_v", "e_v", "soc", "loss_w", "internal_power_w", "terminal_power_w",
    "charge_accepted_fraction",
)

_FLAG_NAMES = ("feasible", "over_current", "under_voltage", "over_voltage", "soc_limit")

_CHUNK_SAMPLES = 16 * 1800
"""Samples per chunk of rows in :func:`simulate_power_profile` (about 0.23 MB per work array)."""


def _sequential_tail(
    row: int,
    start: int,
    power: np.ndarray,
    h_s: float | np.ndarray,
    p: TremblayParams,
    limits: BatteryLimits,
    it_buf: np.ndarray,
    ifl_buf: np.ndarray,
    e: np.ndarray,
    i: np.ndarray,
    flags: dict[str, np.ndarray],
) -> None:
    """Recompute samples ``start..n-1`` of one row with :func:`battery_step` (in place)."""
    n = power.shape[-1]
    dt_all = np.broadcast_to(np.asarray(h_s, dtype=float) * SECONDS_PER_HOUR, (n,))
    state = BatteryState(it_ah=float(it_buf[row, start]), i_filt_a=float(ifl_buf[row, start]))
    cur, emf, its, ifs = [], [], [], []
    fl: list[StepFlags] = []
    for pk, dk in zip(power[row, start:].tolist(), dt_all[start:].tolist()):
        i_k, _, e_k, _, f_k = battery_step(state, pk, dk, p, limits)
        cur.append(i_k)
        emf.append(e_k)
        fl.append(f_k)
        its.append(state.it_ah)
        ifs.append(state.i_filt_a)
    i[row, start:] = cur
    e[row, start:] = emf
    it_buf[row, start + 1:] = its
    ifl_buf[row, start + 1:] = ifs
    f_arr = np.array(fl, dtype=bool).reshape(-1, len(StepFlags._fields))
    for col, name in enumerate(StepFlags._fields):
        flags[name][row, start:] = f_arr[:, col]


def _solve_rows(
    power: np.ndarray,
    h: float | np.ndarray,
    c: float | np.ndarray,
    p: TremblayParams,
    limits: BatteryLimits,
    n_iter: int,
    it_buf: np.ndarray,
    ifl_buf: np.ndarray,
    out: dict[str, np.ndarray],
    flags: dict[str, np.ndarray],
    change: np.ndarray,
    tail_start: np.ndarray,
    work: np.ndarray,
) -> None:
    """Fixed-point solve of :func:`simulate_power_profile` for a block of rows, into ``out``/``flags``.

    Args:
        power: Requested power, shape (m, n) [W].
        h: ``dt / 3600`` [h], float or shape (n,).
        c: ``dt / tau`` [-], float or shape (n,).
        p: Model constants.
        limits: Operating limits.
        n_iter: Number of iterations.
        it_buf: Shape (m, n + 1); column 0 holds it_0 on entry; filled with it_0..it_n [Ah].
        ifl_buf: Shape (m, n + 1); column 0 holds i*_0 on entry; filled with i*_0..i*_n [A].
        out: Float outputs (shape (m, n) views), see :func:`simulate_power_profile`.
        flags: Boolean outputs (shape (m, n) views, all False on entry).
        change: Shape (m,): ``last_change_rel``.
        tail_start: Shape (m,) int: first sample of the sequential tail (n: none).
        work: Scratch, shape (4, m, n).
    """
    q = p.q_ah
    r = p.r_ohm
    it_floor = (1.0 - limits.soc_max) * q
    it_ceil = (1.0 - limits.soc_min) * q
    n_samples = power.shape[-1]
    it0 = it_buf[:, 0].copy()
    it0_max = float(_MAX(it0, axis=None))
    ifl0 = ifl_buf[:, 0].copy()
    ifl0_min = float(_MIN(ifl0, axis=None))
    ifl0_max = float(_MAX(ifl0, axis=None))
    it_start = it_buf[:, :-1]
    it_end = it_buf[:, 1:]
    ifl_start = ifl_buf[:, :-1]
    e = out["e_v"]
    i = out["current_a"]
    tmp, power_4r, power_2, i_prev = work
    np.multiply(power, 4.0 * r, out=power_4r)
    np.multiply(power, 2.0, out=power_2)

    over_current = under_voltage = over_voltage = soc_limit = infeasible = None
    for k in range(n_iter):
        if k == n_iter - 1 and k > 0:
            np.copyto(i_prev, i)
        # 1. E (eq. 9/10) from the state at the start of each sample, then the current from power.
        if k == 0:  # E is constant along each row
            if it0.shape[0] <= 32:
                e_rows = [_ocv_scalar(a, b, p) for a, b in zip(it0.tolist(), ifl0.tolist())]
                e_min = min(e_rows)
                e[...] = np.array(e_rows)[:, None]
            else:
                e[...] = _ocv_array(it0[:, None], ifl0[:, None], p)
                e_min = float(_MIN(e, axis=None))
        else:
            e_min = _ocv_into(e, it_start, ifl_start, tmp, i, p, it_bound, ifl_lo, ifl_hi)
        last = k == n_iter - 1
        np.multiply(e, e, out=tmp)
        tmp -= power_4r  # E^2 - 4 R P
        infeasible = None
        if e_min > 0.0:
            fix = None
            if float(_MIN(tmp, axis=None)) < 0.0:  # P above the maximum power E^2 / (4 R)
                # Where E / (2 R) exceeds the discharge-current limit everywhere, the clamp
                # below gives the same current for the infeasible samples: no fix needed.
                exact = e_min * (0.5 / r) <= limits.i_discharge_max_a
                if last or exact:
                    mask = tmp < 0.0
                    infeasible = mask if last else None
                    fix = mask if exact else None
                np.maximum(tmp, 0.0, out=tmp)
            np.sqrt(tmp, out=tmp)
            tmp += e
            np.divide(power_2, tmp, out=i)  # i = 2 P / (E + sqrt(E^2 - 4 R P))
            if fix is not None:
                rows, cols = np.nonzero(fix)
                i[rows, cols] = e[rows, cols] * (0.5 / r)  # maximum-power current E / (2 R)
        else:  # a depleted sample (E = 0): the general version
            i_req, feas = current_from_power_a(power, e, r)
            i[...] = i_req
            infeasible = ~np.asarray(feas)
        # 2. Current limits, then voltage limits (each only reduces |i|, never reverses it). The
        # flags are only recorded on the last pass.
        over_current = under_voltage = over_voltage = None
        i_max = float(_MAX(i, axis=None))
        i_min = float(_MIN(i, axis=None))
        if i_max > limits.i_discharge_max_a or i_min < -limits.i_charge_max_a:
            if last:
                over_current = i > limits.i_discharge_max_a
                over_current |= i < -limits.i_charge_max_a
            np.minimum(i, limits.i_discharge_max_a, out=i)
            np.maximum(i, -limits.i_charge_max_a, out=i)
        # V >= E - R i_max with E >= e_min: no under-voltage search when that is safe; no
        # over-voltage search without a charging sample.
        v_low = e_min - r * min(i_max, limits.i_discharge_max_a) < limits.v_min_v
        v_high = i_min < 0.0
        if v_low or v_high:
            np.multiply(i, -r, out=tmp)
            tmp += e  # V = E - R i
            v_low = v_low and float(_MIN(tmp, axis=None)) < limits.v_min_v
            v_high = v_high and float(_MAX(tmp, axis=None)) > limits.v_max_v
        if v_low:
            np.subtract(e, limits.v_min_v, out=tmp)
            tmp *= 1.0 / r
            np.maximum(tmp, 0.0, out=tmp)  # largest discharge current (E - v_min) / R
            if last:
                under_voltage = i > tmp
            np.minimum(i, tmp, out=i)
        if v_high:
            np.subtract(e, limits.v_max_v, out=tmp)
            tmp *= 1.0 / r
            np.minimum(tmp, 0.0, out=tmp)  # largest charge current (E - v_max) / R
            if last:
                over_voltage = i < tmp
            np.maximum(i, tmp, out=i)
        # 3. Coulomb count it_{n+1} = it_n + i_n dt_n / 3600, then the SOC limits.
        np.multiply(i, h, out=tmp)
        tmp[:, 0] += it0
        np.add.accumulate(tmp, axis=-1, out=it_end)
        soc_limit = None
        i_raw = None
        if float(_MIN(it_end, axis=None)) < it_floor:
            # Reflection at it_floor: it = c + max(0, running max of (it_floor - c)), c the
            # unclamped count. Where the reflection grows, the pack is full at the end of the
            # sample: it_{n+1} = it_floor and i_n = (it_floor - it_n) / h_n, as in battery_step.
            i_raw = i.copy()
            push = np.subtract(it_floor, it_end, out=tmp)
            np.maximum.accumulate(push, axis=-1, out=push)
            np.maximum(push, 0.0, out=push)
            it_end += push
            soc_limit = np.diff(push, axis=-1, prepend=0.0) > 0.0
            rows, cols = np.nonzero(soc_limit)
            it_end[rows, cols] = it_floor
            h_cols = h if isinstance(h, float) else h[cols]
            i[rows, cols] = np.minimum((it_floor - it_start[rows, cols]) / h_cols, 0.0)
        it_bound = max(float(_MAX(it_end, axis=None)), it0_max)
        if it_bound > it_ceil:
            # Rare: the pack reaches soc_min too. Those rows are clamped on both sides by a loop,
            # from the currents before the reflection.
            bad = np.flatnonzero(_MAX(it_end, axis=-1) > it_ceil)
            i_bad = (i if i_raw is None else i_raw)[bad]
            it_fixed, i_fixed, clamped = _soc_clamp_sequential(
                i_bad, np.broadcast_to(h, (n_samples,)), it0[bad], it_floor, it_ceil
            )
            i[bad] = i_fixed
            it_end[bad] = it_fixed
            if soc_limit is None:
                soc_limit = np.zeros(i.shape, dtype=bool)
            soc_limit[bad] = clamped
            it_bound = it_ceil
        # 4. Filtered current i* (its value after sample n is the start value of sample n + 1).
        # The limits only move currents towards 0, and the lag output lies between its start
        # value and its inputs: bounds of i* for the next E.
        ifl_lo = min(ifl0_min, i_min)
        ifl_hi = max(ifl0_max, min(i_max, limits.i_discharge_max_a))
        if p.tau_s > 0.0:
            _lag_into(i, c, ifl0, ifl_buf[:, 1:], tmp)
        else:
            ifl_buf[:, 1:] = i

    for name, value in (
        ("over_current", over_current),
        ("under_voltage", under_voltage),
        ("over_voltage", over_voltage),
        ("soc_limit", soc_limit),
    ):
        if value is not None:
            flags[name][...] = value
    if infeasible is None:
        flags["feasible"][...] = True
    else:
        np.logical_not(infeasible, out=flags["feasible"])
    charge_limited = [v for v in (over_current, over_voltage, soc_limit) if v is not None]

    if n_iter > 1:
        np.subtract(i, i_prev, out=i_prev)
        np.abs(i_prev, out=i_prev)
        scale = np.maximum(np.maximum(_MAX(i, axis=-1), -_MIN(i, axis=-1)), 1e-300)
        change[...] = _MAX(i_prev, axis=-1) / scale
        unsettled = np.flatnonzero(change > _SEQUENTIAL_TRIGGER) if n_iter >= 3 else ()
        if len(unsettled):
            # Typically the cut-off voltage near empty, where E(it) is too steep for the
            # iteration: finish those rows with the step model from the first sample whose
            # current had not settled.
            for row in list(unsettled):
                start = int(np.argmax(i_prev[row] > _SEQUENTIAL_PREFIX_TOL * scale[row]))
                change[row] = float(_MAX(i_prev[row, :start], axis=None)) / scale[row] if start else 0.0
                tail_start[row] = start
                _sequential_tail(row, start, power, h_s=h, p=p, limits=limits, it_buf=it_buf,
                                 ifl_buf=ifl_buf, e=e, i=i, flags=flags)
            charge_limited = [flags["over_current"], flags["over_voltage"], flags["soc_limit"]]
    else:
        change[...] = np.inf

    voltage = out["voltage_v"]
    np.multiply(i, -r, out=voltage)
    voltage += e
    loss = out["loss_w"]
    np.multiply(i, i, out=loss)
    loss *= r
    terminal = out["terminal_power_w"]
    np.multiply(voltage, i, out=terminal)
    np.add(terminal, loss, out=out["internal_power_w"])
    accepted = out["charge_accepted_fraction"]
    accepted[...] = 1.0
    if float(_MIN(power, axis=None)) < 0.0 and charge_limited:
        # V i / P on the charging samples where a limit bound; exactly 1 elsewhere.
        limited = charge_limited[0].copy()
        for value in charge_limited[1:]:
            limited |= value
        rows, cols = np.nonzero(limited)
        charge = power[rows, cols] < 0.0
        rows, cols = rows[charge], cols[charge]
        ratio = terminal[rows, cols] / power[rows, cols]
        np.minimum(ratio, 1.0, out=ratio)
        np.maximum(ratio, 0.0, out=ratio)
        accepted[rows, cols] = ratio
    soc = out["soc"]
    np.multiply(it_start, -1.0 / q, out=soc)
    soc += 1.0
