"""Traction battery: the Tremblay-Dessaint Li-ion pack model (study Sec. 4.2, eq. 9 and 10).

Every equation of the pack has its one home here; the backward model's profile solver
(:mod:`twin.backward.battery_solver`) and the forward model's step loop both call them.

* :class:`TremblayParams`, :func:`tremblay_params_from_datasheet`, :func:`tremblay_params`: the model
  constants (E0, K, A, B, Q, R, tau), fitted exactly to three datasheet points.
* :func:`open_circuit_voltage_v` (the controlled source E of eq. 9/10), :func:`terminal_voltage_v`,
  :func:`current_from_power_a`, the voltage-window currents :func:`discharge_current_cap_a` and
  :func:`charge_current_cap_a`, and :func:`power_limits_w`: the most power the pack accepts when
  charging and can give when discharging, within its voltage, current and SOC limits.
* :func:`filter_step` (the filtered current i*), :func:`coulomb_step` (the SOC integration with its
  limits), :func:`state_of_charge`, :func:`extracted_charge_ah`.
* :class:`BatteryState`, :func:`battery_step`: one time step of the pack, the discrete model itself.

One form for floats and arrays: the equations are written once, in :func:`_equations`, with plain
arithmetic and the functions it is given (exp, expm1, sqrt, maximum, minimum). They are instantiated on
:mod:`math` for floats (the forward loop calls them every step, where 0-d numpy would cost about ten
times as much) and on numpy ufuncs for arrays (the profile solver); the public functions dispatch on the
argument type. Tests compare the two instances element by element over the operating range.

The operating limits are the pack section of the parameters, :class:`twin.config.Battery`
(``min_voltage_v``, ``max_voltage_v``, ``max_discharge_current_a``, ``max_charge_current_a``,
``soc_min``, ``soc_max``); its numbers live in ``models/van/params.yaml``.

Conventions:

* Current ``i`` [A] is positive when the pack **discharges**; terminal power ``P = V i`` [W] too.
* ``it`` [Ah] is the charge extracted since full (it grows while discharging); ``SOC = 1 - it / Q``.
* The filtered current ``i*`` [A] is ``i`` through ``1 / (1 + tau s)``; its sign selects the
  discharge equation (9) (``i* >= 0``) or the charge equation (10) (``i* < 0``).
* Zero-order hold: within step n the state (it_n, i*_n) is the value at the START of the step; E_n,
  i_n and V_n = E_n - R i_n hold over the step, and it_{n+1} = it_n + i_n dt_n / 3600.

Only numpy and the standard library are imported (no MuJoCo, no pandas).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from twin.errors import TwinInputError
from twin.units import AS_TO_AH

if TYPE_CHECKING:
    from twin.config import Battery

__all__ = [
    "BatteryState",
    "StepFlags",
    "TremblayParams",
    "battery_step",
    "charge_current_cap_a",
    "coulomb_step",
    "current_from_power_a",
    "discharge_current_cap_a",
    "extracted_charge_ah",
    "filter_step",
    "open_circuit_voltage_v",
    "power_limits_w",
    "state_of_charge",
    "terminal_voltage_v",
    "tremblay_params",
    "tremblay_params_from_datasheet",
]

CHARGE_SHIFT_FRACTION = 0.1
"""The ``0.1 Q`` shift of eq. (10) that keeps the charge polarisation term finite at full charge."""

_CHARGE_DENOMINATOR_FLOOR_FRACTION = 1.0e-3
"""Floor of ``it + 0.1 Q`` in eq. (10), as a fraction of Q (only reached when SOC > 1.099)."""

_EMPTY_GUARD_FRACTION = 1.0 - 1.0e-12
"""``it`` is held at or below this fraction of Q in eq. (9/10): the equation stays finite at and beyond
empty, where its polarisation term (K > 0) takes E far below 0 V, floored to 0 V."""

_DENOMINATOR_FLOOR_V = 1.0e-200
"""Floor of ``E + sqrt(E^2 - 4 R P)``: it is only 0 for E = 0 and P >= 0, where the current is 0."""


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
        k_v_per_ah: Polarisation constant K [V/Ah], > 0; multiplied by ``i*`` it also acts as a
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
        if self.k_v_per_ah <= 0.0 or self.a_v < 0.0 or self.b_per_ah < 0.0:
            raise TwinInputError(
                "TremblayParams: need k_v_per_ah > 0, a_v >= 0 and b_per_ah >= 0, got "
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

    Check values: ``standards.md`` 6.2 (the MathWorks A123 cell) and 6.3 (the GMTA-E1 pack).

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


def tremblay_params(battery: Battery) -> TremblayParams:
    """Model constants of a pack from its parameters (the datasheet points of ``params.yaml``)."""
    b = battery
    return tremblay_params_from_datasheet(
        v_full_v=b.full_voltage_v, v_exp_v=b.exponential_voltage_v, v_nom_v=b.nominal_voltage_v,
        q_ah=b.max_capacity_ah, q_nom_ah=b.nominal_capacity_ah, q_exp_ah=b.exponential_capacity_ah,
        r_ohm=b.internal_resistance_ohm, i_nom_a=b.nominal_current_a, tau_s=b.response_time_s)


def state_of_charge(it_ah: np.ndarray | float, q_ah: float) -> np.ndarray | float:
    """State of charge ``SOC = 1 - it / Q`` [-] (1 = full) from the extracted charge it [Ah]."""
    return 1.0 - it_ah / q_ah


def extracted_charge_ah(soc: np.ndarray | float, q_ah: float) -> np.ndarray | float:
    """Extracted charge ``it = (1 - SOC) Q`` [Ah], the inverse of :func:`state_of_charge`."""
    return (1.0 - soc) * q_ah


# --------------------------------------------------------------------------------------------
# The equations, written once for floats and arrays
# --------------------------------------------------------------------------------------------


def _equations(
    exp: Callable, expm1: Callable, sqrt: Callable, maximum: Callable, minimum: Callable
) -> SimpleNamespace:
    """The pack's equations on the given elementary functions (:mod:`math`, or numpy ufuncs).

    The model's branches on the state (charge or discharge, the guards) are written with ``maximum``
    and ``minimum``, never with ``if``, so that the same lines evaluate elementwise on arrays.
    """

    def ocv(it, i_filt, p):  # noqa: ANN001, ANN202 - float or array
        # max(i*, 0) / (Q - it) + min(i*, 0) / (it + 0.1 Q) picks the i* term of eq. (9) or (10).
        # it is held just below Q: there (and beyond) the polarisation term diverges and E is 0 V.
        q = p.q_ah
        it = minimum(it, _EMPTY_GUARD_FRACTION * q)
        charge_den = maximum(it + CHARGE_SHIFT_FRACTION * q, _CHARGE_DENOMINATOR_FLOOR_FRACTION * q)
        polarisation = (it + maximum(i_filt, 0.0)) / (q - it) + minimum(i_filt, 0.0) / charge_den
        e = p.e0_v + p.a_v * exp(-p.b_per_ah * it) - p.k_v_per_ah * q * polarisation
        return maximum(e, 0.0)

    def current_from_power(power, e, r):  # noqa: ANN001, ANN202
        # Returns the discriminant too: P is deliverable where it is >= 0.
        disc = e * e - 4.0 * r * power
        i = 2.0 * power / maximum(e + sqrt(maximum(disc, 0.0)), _DENOMINATOR_FLOOR_V)
        # Above the maximum power (disc < 0) the expression exceeds E / (2 R): the cap gives the
        # maximum-power current there and never binds elsewhere.
        return minimum(i, e * (0.5 / r)), disc

    def discharge_cap(e, p, limits):  # noqa: ANN001, ANN202
        return maximum((e - limits.min_voltage_v) * (1.0 / p.r_ohm), 0.0)

    def charge_cap(e, p, limits):  # noqa: ANN001, ANN202
        return minimum((e - limits.max_voltage_v) * (1.0 / p.r_ohm), 0.0)

    def power_limits(it, i_filt, p, limits):  # noqa: ANN001, ANN202
        e = ocv(it, i_filt, p)
        r = p.r_ohm
        i_charge = maximum(charge_cap(e, p, limits), -limits.max_charge_current_a)
        i_discharge = minimum(minimum(discharge_cap(e, p, limits), limits.max_discharge_current_a),
                              e * (0.5 / r))
        not_full = it > extracted_charge_ah(limits.soc_max, p.q_ah)
        not_empty = it < extracted_charge_ah(limits.soc_min, p.q_ah)
        return (r * i_charge - e) * i_charge * not_full, (e - r * i_discharge) * i_discharge * not_empty

    def filter_step(i_filt, i, dt_s, tau_s):  # noqa: ANN001, ANN202
        if tau_s > 0.0:
            return i_filt - expm1(-dt_s / tau_s) * (i - i_filt)
        return i + 0.0 * i_filt

    return SimpleNamespace(ocv=ocv, current_from_power=current_from_power, discharge_cap=discharge_cap,
                           charge_cap=charge_cap, power_limits=power_limits, filter_step=filter_step)


def _fmax(a: float, b: float) -> float:
    return a if a > b else b


def _fmin(a: float, b: float) -> float:
    return a if a < b else b


_FLOAT = _equations(math.exp, math.expm1, math.sqrt, _fmax, _fmin)
"""The equations on floats (the forward loop, :func:`battery_step`)."""

_ARRAY = _equations(np.exp, np.expm1, np.sqrt, np.maximum, np.minimum)
"""The same equations on numpy arrays (the profile solver, array arguments)."""


def _floats(*values: object) -> bool:
    return all(isinstance(v, (float, int)) for v in values)


def _arrays(*values: object) -> list[np.ndarray]:
    return [np.asarray(v, dtype=float) for v in values]


# --------------------------------------------------------------------------------------------
# Public equations (float or array arguments)
# --------------------------------------------------------------------------------------------


def open_circuit_voltage_v(
    it_ah: np.ndarray | float, i_filt_a: np.ndarray | float, p: TremblayParams
) -> np.ndarray | float:
    """Controlled voltage source E of the Tremblay-Dessaint model (study eq. 9 and 10).

    Discharge, ``i* >= 0`` (eq. 9)::

        E = E0 - K Q / (Q - it) * i* - K Q / (Q - it) * it + A exp(-B it)

    Charge, ``i* < 0`` (eq. 10)::

        E = E0 - K Q / (it + 0.1 Q) * i* - K Q / (Q - it) * it + A exp(-B it)

    Both agree at ``i* = 0`` (the rest voltage); the branch is chosen elementwise by the sign of i*.
    Outside the model's domain: E = 0 V for a depleted pack (``it >= Q``, where the equation is
    singular), E floored at 0 V everywhere (it plunges towards minus infinity just below Q), and
    ``it + 0.1 Q`` floored at ``0.001 Q`` so that E stays finite far above full (SOC > 1.099).

    Args:
        it_ah: Extracted charge it [Ah]; float or array.
        i_filt_a: Filtered current i* [A], positive = discharge; broadcast with ``it_ah``.
        p: Model constants.

    Returns:
        E [V] >= 0 (a float for float arguments).
    """
    if _floats(it_ah, i_filt_a):
        return _FLOAT.ocv(float(it_ah), float(i_filt_a), p)
    return _ARRAY.ocv(*_arrays(it_ah, i_filt_a), p)


def terminal_voltage_v(
    it_ah: np.ndarray | float,
    i_filt_a: np.ndarray | float,
    current_a: np.ndarray | float,
    p: TremblayParams,
) -> np.ndarray | float:
    """Terminal voltage ``V = E(it, i*) - R i`` [V], E from :func:`open_circuit_voltage_v`.

    Args:
        it_ah: Extracted charge it [Ah].
        i_filt_a: Filtered current i* [A], positive = discharge.
        current_a: Current i [A], positive = discharge.
        p: Model constants.
    """
    if not _floats(current_a):
        current_a = np.asarray(current_a, dtype=float)
    return open_circuit_voltage_v(it_ah, i_filt_a, p) - p.r_ohm * current_a


def current_from_power_a(
    power_w: np.ndarray | float, e_v: np.ndarray | float, r_ohm: float
) -> tuple[np.ndarray | float, np.ndarray | bool]:
    """Current that delivers a terminal power from a source E behind a resistance R.

    Solves ``P = (E - R i) i`` for the smaller-magnitude (physical) root in the cancellation-free
    form ``i = 2 P / (E + sqrt(E^2 - 4 R P))``, valid for discharge and charge alike. Where P exceeds
    the maximum power ``E^2 / (4 R)`` no current delivers it: there the maximum-power current
    ``E / (2 R)`` is returned and ``feasible`` is False. With E = 0 (a depleted pack) a discharge
    request gives 0 A and is infeasible.

    Args:
        power_w: Terminal power P [W], positive = discharge.
        e_v: Source voltage E [V] >= 0, broadcast with ``power_w``.
        r_ohm: Internal resistance R [ohm] > 0.

    Returns:
        ``(current_a, feasible)``: i [A] (positive = discharge) and whether P was deliverable
        (a float and a bool for float arguments).
    """
    if _floats(power_w, e_v):
        current, disc = _FLOAT.current_from_power(float(power_w), float(e_v), r_ohm)
    else:
        current, disc = _ARRAY.current_from_power(*_arrays(power_w, e_v), r_ohm)
    return current, disc >= 0.0


def discharge_current_cap_a(e_v: np.ndarray | float, p: TremblayParams, limits: Battery) -> np.ndarray | float:
    """Largest discharge current [A] >= 0 that keeps ``V = E - R i`` at or above ``min_voltage_v``."""
    if _floats(e_v):
        return _FLOAT.discharge_cap(float(e_v), p, limits)
    return _ARRAY.discharge_cap(np.asarray(e_v, dtype=float), p, limits)


def charge_current_cap_a(e_v: np.ndarray | float, p: TremblayParams, limits: Battery) -> np.ndarray | float:
    """Most negative (charge) current [A] <= 0 that keeps ``V = E - R i`` at or below ``max_voltage_v``."""
    if _floats(e_v):
        return _FLOAT.charge_cap(float(e_v), p, limits)
    return _ARRAY.charge_cap(np.asarray(e_v, dtype=float), p, limits)


def power_limits_w(
    it_ah: np.ndarray | float, i_filt_a: np.ndarray | float, p: TremblayParams, limits: Battery
) -> tuple[np.ndarray | float, np.ndarray | float]:
    """The most terminal power the pack accepts when charging and can give when discharging, now.

    With E from the state (it, i*), the charge current is limited by ``max_charge_current_a`` and by
    ``V = E - R i <= max_voltage_v``; the discharge current by ``max_discharge_current_a``, by
    ``V >= min_voltage_v`` and by the maximum-power current ``E / (2 R)``. The powers are ``|V i|`` at
    those currents; charging stops at ``soc_max`` and discharging at ``soc_min`` (0 W there). Over a
    step of finite length :func:`coulomb_step` may cut the current further near those SOC limits.

    Args:
        it_ah: Extracted charge it [Ah].
        i_filt_a: Filtered current i* [A], positive = discharge.
        p: Model constants.
        limits: The pack's parameters (:class:`twin.config.Battery`).

    Returns:
        ``(charge_w, discharge_w)``, both >= 0 [W] (floats for float arguments).
    """
    if _floats(it_ah, i_filt_a):
        return _FLOAT.power_limits(float(it_ah), float(i_filt_a), p, limits)
    return _ARRAY.power_limits(*_arrays(it_ah, i_filt_a), p, limits)


def filter_step(
    i_filt_a: np.ndarray | float, current_a: np.ndarray | float, dt_s: np.ndarray | float, tau_s: float
) -> np.ndarray | float:
    """Filtered current i* after a step of length dt with the current i held (exact for ``1 / (1 + tau s)``).

    ``i*_new = i* + (1 - exp(-dt / tau)) (i - i*)``; ``tau = 0`` gives ``i*_new = i`` (no filter).
    """
    if _floats(i_filt_a, current_a, dt_s):
        return _FLOAT.filter_step(float(i_filt_a), float(current_a), float(dt_s), tau_s)
    return _ARRAY.filter_step(*_arrays(i_filt_a, current_a, dt_s), tau_s)


def coulomb_step(
    it_ah: float, current_a: float, h_h: float, it_floor_ah: float, it_ceil_ah: float
) -> tuple[float, float, bool]:
    """SOC integration over one step: ``it + i h``, the current cut so that it stays in its limits.

    A charge current that would take ``it`` below ``it_floor_ah`` (the pack full at ``soc_max``) is
    cut to the one that fills the pack exactly at the end of the step; a discharge current that would
    take it above ``it_ceil_ah`` (``soc_min``) likewise. On floats (sequential by nature).

    Args:
        it_ah: Extracted charge at the start of the step [Ah].
        current_a: Current over the step [A], positive = discharge.
        h_h: Step length [h] (``dt / 3600``).
        it_floor_ah: ``(1 - soc_max) Q`` [Ah].
        it_ceil_ah: ``(1 - soc_min) Q`` [Ah].

    Returns:
        ``(it_end_ah, current_a, clamped)``: it after the step, the accepted current and whether a
        SOC limit bound.
    """
    it_new = it_ah + current_a * h_h
    if current_a < 0.0 and it_new < it_floor_ah:
        if it_ah > it_floor_ah:
            return it_floor_ah, (it_floor_ah - it_ah) / h_h, True
        return it_ah, 0.0, True
    if current_a > 0.0 and it_new > it_ceil_ah:
        if it_ah < it_ceil_ah:
            return it_ceil_ah, (it_ceil_ah - it_ah) / h_h, True
        return it_ah, 0.0, True
    return it_new, current_a, False


# --------------------------------------------------------------------------------------------
# One time step of the pack
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class BatteryState:
    """Mutable state of the pack for :func:`battery_step`.

    Attributes:
        it_ah: Extracted charge it [Ah] (0 = full).
        i_filt_a: Filtered current i* [A], positive = discharge.
    """

    it_ah: float
    i_filt_a: float = 0.0

    @classmethod
    def from_soc(cls, soc: float, p: TremblayParams, i_filt_a: float = 0.0) -> BatteryState:
        """State at a given SOC [-] and filtered current [A]."""
        return cls(it_ah=extracted_charge_ah(soc, p.q_ah), i_filt_a=i_filt_a)


class StepFlags(NamedTuple):
    """Which limits bound in one :func:`battery_step` (all False in normal operation).

    Attributes:
        feasible: The requested power was at most the maximum power E^2 / (4 R).
        over_current: The current was clamped to ``max_discharge_current_a`` / ``-max_charge_current_a``.
        under_voltage: The discharge current was reduced to keep ``V >= min_voltage_v``.
        over_voltage: The charge current was reduced to keep ``V <= max_voltage_v``.
        soc_limit: The current was reduced to stay within [soc_min, soc_max].
    """

    feasible: bool
    over_current: bool
    under_voltage: bool
    over_voltage: bool
    soc_limit: bool


def battery_step(
    state: BatteryState,
    power_w: float,
    dt_s: float,
    p: TremblayParams,
    limits: Battery,
) -> tuple[float, float, float, float, StepFlags]:
    """Advance the pack by one step of a requested terminal power (zero-order hold, on floats).

    1. E from the state at the start of the step (:func:`open_circuit_voltage_v`).
    2. The current from power (:func:`current_from_power_a`).
    3. Limits, each only reducing the current's magnitude: the current limits, then the voltage
       window (:func:`discharge_current_cap_a`, :func:`charge_current_cap_a`), then the SOC limits
       over the step (:func:`coulomb_step`, which also advances it).
    4. The filtered current (:func:`filter_step`).

    The accepted terminal power is ``V i``; when a limit bound it differs from ``power_w`` and the
    caller supplies the rest (friction brakes when charging).

    Args:
        state: Pack state, updated in place.
        power_w: Requested terminal power P [W], positive = discharge.
        dt_s: Step length [s] > 0.
        p: Model constants.
        limits: The pack's parameters (:class:`twin.config.Battery`).

    Returns:
        ``(current_a, terminal_voltage_v, e_v, loss_w, flags)``: i [A], ``V = E - R i`` [V], E [V],
        the ohmic loss ``R i^2`` [W] and the :class:`StepFlags`.
    """
    f = _FLOAT
    r = p.r_ohm
    it = state.it_ah
    i_filt = state.i_filt_a
    e = f.ocv(it, i_filt, p)
    i, disc = f.current_from_power(power_w, e, r)
    feasible = disc >= 0.0

    over_current = under_voltage = over_voltage = False
    if i > limits.max_discharge_current_a:
        i = limits.max_discharge_current_a
        over_current = True
    elif i < -limits.max_charge_current_a:
        i = -limits.max_charge_current_a
        over_current = True
    if i > 0.0:
        cap = f.discharge_cap(e, p, limits)
        if i > cap:
            i = cap
            under_voltage = True
    elif i < 0.0:
        cap = f.charge_cap(e, p, limits)
        if i < cap:
            i = cap
            over_voltage = True

    q = p.q_ah
    state.it_ah, i, soc_limit = coulomb_step(
        it, i, dt_s * AS_TO_AH, extracted_charge_ah(limits.soc_max, q), extracted_charge_ah(limits.soc_min, q))
    state.i_filt_a = f.filter_step(i_filt, i, dt_s, p.tau_s)
    return (
        i,
        e - r * i,
        e,
        r * i * i,
        StepFlags(feasible, over_current, under_voltage, over_voltage, soc_limit),
    )
