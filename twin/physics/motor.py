"""Traction motor of the GMTA-E1: torque envelope, induction-machine loss model and loss map.

The van has one three-phase, four-pole induction motor (15 hp nominal, 25.92 kW peak; study
Sec. 3 and Table 1) fed from a 105 V battery through a voltage-source inverter. This module holds
every equation of that drive:

* :func:`torque_limit_nm`: the torque envelope (constant torque, then constant power, then a
  short linear taper to zero above the maximum speed).
* :func:`induction_loss_w`, :func:`induction_loss_breakdown`: a physically based loss model of
  motor **and** inverter (DC bus to shaft), valid in both motoring and generating quadrants; its
  coefficients (:class:`twin.config.MotorLossModel`) live in ``models/van/params.yaml``
  (``motor.loss_model``; calibration: ``models/van/MOTOR.md``).
* :class:`MotorMap`: the rectangular loss map (shipped as ``models/van/motor_map.csv``,
  generated from the model by ``models/van/make_motor_map.py``, or built in memory by
  :func:`loss_map_from_model`) with vectorised bilinear interpolation.

Sign convention (the project's): ``torque_nm`` is the shaft torque the motor applies to the
driveline, ``speed_rad_s`` the shaft speed. Mechanical power ``P_mech = T*omega`` is positive
when motoring and negative when generating (regeneration). Every loss is a non-negative power in
W, and the electrical (DC-bus) power is ``P_elec = T*omega + P_loss`` in both quadrants, so losses
raise the power drawn when motoring and lower the power returned when generating.

All functions take floats or numpy arrays of any (broadcastable) shape. Only numpy is imported.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from twin.config import MotorLossModel, MotorMapGrid
from twin.errors import TwinInputError

__all__ = [
    "MotorMap",
    "flux_fraction",
    "induction_loss_breakdown",
    "induction_loss_w",
    "loss_map_from_model",
    "torque_limit_nm",
]

_MAP_COLUMNS = ("speed_rad_s", "torque_nm", "loss_w")

# Mean of |sin| over a period times sqrt(2): average rectified current per RMS ampere, 2*sqrt(2)/pi.
_RECTIFIED_MEAN_PER_RMS = 2.0 * math.sqrt(2.0) / math.pi


# --------------------------------------------------------------------------------------------
# Torque envelope
# --------------------------------------------------------------------------------------------


def within_envelope(torque_nm: np.ndarray, speed_rad_s: np.ndarray, peak_torque_nm: float, peak_power_w: float,
                    max_speed_rad_s: float, tol_nm: float = 0.0) -> np.ndarray:
    """Whether a shaft torque (>= 0) at a speed (>= 0) lies within the envelope of `torque_limit_nm` and
    at or below the speed limit, to `tol_nm`: T <= T_peak, T w <= P_peak (the constant-power branch,
    without a division) and w <= w_max. A test checks it against `torque_limit_nm` point by point."""
    ok = torque_nm <= peak_torque_nm + tol_nm
    ok &= torque_nm * speed_rad_s <= peak_power_w + tol_nm * speed_rad_s
    ok &= speed_rad_s <= max_speed_rad_s
    return ok


def torque_limit_nm(
    speed_rad_s: np.ndarray | float,
    peak_torque_nm: float,
    peak_power_w: float,
    max_speed_rad_s: float,
    taper_rad_s: float,
) -> np.ndarray | float:
    """Largest shaft-torque magnitude the drive can give at a shaft speed.

    Equation, with ``w = |omega|``::

        T_env(w) = min(T_peak, P_peak / w)                          for w <= w_max
        T_env(w) = T_env(w_max) * max(0, 1 - (w - w_max) / w_taper)  for w >  w_max

    The first branch is the usual constant-torque region below the base speed
    ``w_base = P_peak / T_peak`` and the constant-power (field-weakening) region above it. The
    second branch ramps the torque linearly to zero over ``w_taper`` above ``w_max``, so that
    ``w_max`` acts as a speed limit without a discontinuous torque step (which a time-stepping
    model would chatter on). The van's ``w_taper`` is ``motor.speed_limit_taper_fraction * w_max``
    (0.02 x 386 = 7.7 rad/s).

    The envelope is a magnitude and symmetric in speed. It is used for motoring and, with the
    regenerative peak values passed in, for generating; the caller applies the sign.

    Source: standard two-region envelope of a field-oriented induction drive; values for the van
    in ``models/van/params.yaml`` (peak power from Table 1 of the study, peak torque and maximum
    speed chosen, see the README there).

    Args:
        speed_rad_s: Shaft speed omega [rad/s]; either sign.
        peak_torque_nm: Peak torque T_peak [N m], > 0.
        peak_power_w: Peak mechanical power P_peak [W], > 0.
        max_speed_rad_s: Maximum speed w_max [rad/s], > 0.
        taper_rad_s: Width w_taper of the linear taper above ``max_speed_rad_s`` [rad/s], > 0.

    Returns:
        Torque magnitude T_env >= 0 [N m], same shape as ``speed_rad_s`` (a float for a scalar).

    Raises:
        ValueError: If a peak value, the maximum speed or the taper is not positive and finite.
    """
    if isinstance(speed_rad_s, float) and peak_torque_nm > 0.0 and peak_power_w > 0.0 and taper_rad_s > 0.0:
        # scalar fast path (np.float64 included) for the time-stepping model: the same equation
        w = abs(speed_rad_s)
        if w <= max_speed_rad_s:
            return peak_torque_nm if w * peak_torque_nm <= peak_power_w else peak_power_w / w
        at_max = min(peak_torque_nm, peak_power_w / max_speed_rad_s)
        return at_max * min(1.0, max(0.0, 1.0 - (w - max_speed_rad_s) / taper_rad_s))
    for name, value in (
        ("peak_torque_nm", peak_torque_nm),
        ("peak_power_w", peak_power_w),
        ("max_speed_rad_s", max_speed_rad_s),
        ("taper_rad_s", taper_rad_s),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"torque_limit_nm: {name} must be positive and finite, got {value!r}")

    w = np.abs(np.asarray(speed_rad_s, dtype=float))
    # min(T_peak, P_peak / w) with w clamped to [w_base, w_max] (below the base speed the torque
    # limit governs, above w_max the value at w_max), times the taper (1 up to w_max): the same
    # two-branch equation in five array operations
    w_base = peak_power_w / peak_torque_nm
    out = np.maximum(w, min(w_base, max_speed_rad_s))
    np.minimum(out, max_speed_rad_s, out=out)
    np.divide(peak_power_w, out, out=out)
    np.minimum(out, peak_torque_nm, out=out)
    if out.ndim == 0 or w.size and float(w.max()) > max_speed_rad_s:  # the taper is 1 up to w_max
        out *= np.minimum(np.maximum(1.0 - (w - max_speed_rad_s) / taper_rad_s, 0.0), 1.0)
    return out if out.ndim else float(out)


# --------------------------------------------------------------------------------------------
# Induction-machine loss model
# --------------------------------------------------------------------------------------------


def flux_fraction(speed_rad_s: np.ndarray | float, base_speed_rad_s: float) -> np.ndarray | float:
    """Air-gap (rotor) flux as a fraction of rated flux, with field weakening above base speed.

    Equation, with ``w = |omega|``::

        phi(w) = 1               for w <= w_base
        phi(w) = w_base / w      for w >  w_base

    Above base speed the inverter output voltage is at its limit, and the back-EMF
    ``~ phi * w`` is held constant by reducing the flux in inverse proportion to speed.

    Source: textbook constant-voltage field weakening (e.g. Bose, *Modern Power Electronics and
    AC Drives*, ch. 8).

    Args:
        speed_rad_s: Shaft speed omega [rad/s]; either sign.
        base_speed_rad_s: Base speed w_base [rad/s], > 0.

    Returns:
        phi in (0, 1] [-], same shape as ``speed_rad_s``.
    """
    w = np.abs(np.asarray(speed_rad_s, dtype=float))
    out = base_speed_rad_s / np.maximum(w, base_speed_rad_s)
    return out if out.ndim else float(out)


def induction_loss_breakdown(
    speed_rad_s: np.ndarray | float,
    torque_nm: np.ndarray | float,
    p: MotorLossModel,
) -> dict[str, np.ndarray]:
    """Loss components of the induction motor + inverter at a shaft operating point.

    Model (field-oriented control, per-phase RMS currents, ``w = |omega|``, ``m`` phases)::

        phi   = min(1, w_base / w)                       flux, per unit of rated (field weakening)
        I_q   = |T| / (k_t * phi)                        torque current          [A]
        I_d   = I_m * phi                                magnetising current     [A]
        I_s   = sqrt(I_d^2 + I_q^2)                      stator current          [A]
        P_cu  = m * (R_s * I_s^2 + R_r * I_q^2)          stator + rotor copper   [W]
        P_inv = m * (2*sqrt(2)/pi) * V_0 * I_s           inverter conduction/switching [W]
        f_e   = p * w / (2*pi)                           electrical frequency    [Hz]
        P_fe  = (k_h * f_e + k_e * f_e^2) * phi^2        iron (Steinmetz, flux exponent 2) [W]
        P_me  = c_f * w + c_w * w^2                      friction + windage      [W]
        P_0                                              fixed (controls)        [W]

    The rotor copper term is the slip loss: with rotor-flux orientation the referred rotor
    current equals the torque current, so ``m R_r I_q^2 = s * P_airgap``. Slip frequency is
    neglected in ``f_e`` (a few per cent) and rotor iron loss (at slip frequency) is neglected.
    The torque current is computed from the shaft torque, not the air-gap torque; the difference
    (the friction torque, < 1 N m) is below 1 % of the rated torque.

    Quadrants: every term depends on |T| and |omega| only, so the model is symmetric between
    motoring (T*omega > 0) and generating (T*omega < 0). Mechanical losses are charged to the
    electrical side in both quadrants: with ``P_elec = T*omega + P_loss`` they reduce the
    regenerated power, as they should when T is the shaft torque.

    Source: standard induction-machine equivalent circuit and loss separation (IEC 60034-2-1
    loss categories); coefficients from ``motor.loss_model`` in ``models/van/params.yaml``.

    Args:
        speed_rad_s: Shaft speed omega [rad/s]; either sign.
        torque_nm: Shaft torque T [N m]; + motoring for omega > 0, - generating.
        p: Loss-model coefficients.

    Returns:
        Dict of arrays broadcast to a common shape (0-d for scalar inputs), all >= 0 [W]: ``copper_w`` (stator + rotor),
        ``iron_w``, ``mechanical_w`` (friction + windage), ``inverter_w`` (conduction and
        switching) and ``fixed_w``. They sum to :func:`induction_loss_w`.
    """
    w, t = np.broadcast_arrays(
        np.abs(np.asarray(speed_rad_s, dtype=float)), np.abs(np.asarray(torque_nm, dtype=float))
    )
    phi = p.base_speed_rad_s / np.maximum(w, p.base_speed_rad_s)
    i_q_a = t / (p.torque_constant_nm_per_a * phi)
    i_d_a = p.magnetising_current_a * phi
    i_s_sq_a2 = i_d_a**2 + i_q_a**2
    m = float(p.n_phases)

    copper_w = m * (p.stator_resistance_ohm * i_s_sq_a2 + p.rotor_resistance_ohm * i_q_a**2)
    inverter_w = m * _RECTIFIED_MEAN_PER_RMS * p.inverter_threshold_v * np.sqrt(i_s_sq_a2)
    f_e_hz = p.pole_pairs * w / (2.0 * math.pi)
    iron_w = (p.hysteresis_w_per_hz * f_e_hz + p.eddy_w_per_hz2 * f_e_hz**2) * phi**2
    mechanical_w = p.friction_w_per_rad_s * w + p.windage_w_s2_per_rad2 * w**2
    fixed_w = np.full(w.shape, p.fixed_loss_w)
    return {
        "copper_w": np.asarray(copper_w),
        "iron_w": np.asarray(iron_w),
        "mechanical_w": np.asarray(mechanical_w),
        "inverter_w": np.asarray(inverter_w),
        "fixed_w": fixed_w,
    }


def induction_loss_w(
    speed_rad_s: np.ndarray | float,
    torque_nm: np.ndarray | float,
    p: MotorLossModel,
) -> np.ndarray | float:
    """Total loss of the induction motor + inverter (DC bus to shaft) at an operating point.

    Equation: ``P_loss = P_cu + P_inv + P_fe + P_me + P_0`` (terms in
    :func:`induction_loss_breakdown`); ``P_loss >= 0`` in every quadrant, and the DC-bus power is
    ``P_elec = T*omega + P_loss`` (positive = drawn from the battery).

    Source: :func:`induction_loss_breakdown`.

    Args:
        speed_rad_s: Shaft speed omega [rad/s]; either sign.
        torque_nm: Shaft torque T [N m]; + motoring for omega > 0, - generating.
        p: Loss-model coefficients.

    Returns:
        Total loss [W] >= 0, broadcast shape of the inputs (a float for scalar inputs).
    """
    parts = induction_loss_breakdown(speed_rad_s, torque_nm, p)
    total = parts["copper_w"] + parts["inverter_w"] + parts["iron_w"] + parts["mechanical_w"] + parts["fixed_w"]
    return total if total.ndim else float(total)


# --------------------------------------------------------------------------------------------
# Loss map
# --------------------------------------------------------------------------------------------


def _validate_grid(speed_rad_s: np.ndarray, torque_nm: np.ndarray, loss_w: np.ndarray, source: str) -> None:
    """Raise TwinInputError naming ``source`` if the grid arrays do not form a valid loss map."""
    if speed_rad_s.ndim != 1 or torque_nm.ndim != 1:
        raise TwinInputError(f"{source}: speed_rad_s and torque_nm must be 1-D grids")
    if speed_rad_s.size < 2 or torque_nm.size < 2:
        raise TwinInputError(
            f"{source}: the grid needs at least 2 speeds and at least 2 torques, "
            f"got {speed_rad_s.size} x {torque_nm.size}"
        )
    if loss_w.shape != (speed_rad_s.size, torque_nm.size):
        raise TwinInputError(
            f"{source}: loss_w has shape {loss_w.shape}, expected (n_speed, n_torque) = "
            f"({speed_rad_s.size}, {torque_nm.size})"
        )
    for name, arr in (("speed_rad_s", speed_rad_s), ("torque_nm", torque_nm), ("loss_w", loss_w)):
        if not np.all(np.isfinite(arr)):
            raise TwinInputError(f"{source}: non-finite (NaN or inf) value in {name}")
    if np.any(np.diff(speed_rad_s) <= 0.0) or np.any(np.diff(torque_nm) <= 0.0):
        raise TwinInputError(f"{source}: speed_rad_s and torque_nm grids must be strictly increasing")
    if speed_rad_s[0] != 0.0:
        raise TwinInputError(f"{source}: the speed grid must start at 0 rad/s, starts at {float(speed_rad_s[0])!r}")
    if not (torque_nm[0] < 0.0 < torque_nm[-1]):
        missing = "generating (torque < 0)" if torque_nm[0] >= 0.0 else "motoring (torque > 0)"
        raise TwinInputError(
            f"{source}: missing quadrant: no {missing} torques; the torque grid spans "
            f"{float(torque_nm[0])!r}..{float(torque_nm[-1])!r} N m and must reach both sides of 0"
        )
    if np.any(loss_w < 0.0):
        raise TwinInputError(f"{source}: negative loss_w value (min {float(loss_w.min())!r} W); losses must be >= 0")


def _uniform_step(grid: np.ndarray) -> float | None:
    """The spacing of a uniform grid, None if the grid is not uniform."""
    step = (grid[-1] - grid[0]) / (grid.size - 1)
    return float(step) if np.allclose(np.diff(grid), step, rtol=1e-12, atol=0.0) else None


def _bracket(grid: np.ndarray, x: np.ndarray, step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cell index and fractional position of each ``x`` on a strictly increasing ``grid``.

    ``x`` is clamped to ``[grid[0], grid[-1]]``; index ``i`` is in ``[0, n-2]`` and the fraction
    ``u = (x - grid[i]) / (grid[i+1] - grid[i])`` in ``[0, 1]``.
    """
    xc = np.minimum(np.maximum(x, grid[0]), grid[-1])
    if step is not None:  # uniform grid (see _uniform_step): arithmetic instead of a search
        pos = xc - grid[0]
        pos *= 1.0 / step
        i = np.minimum(pos.astype(np.intp), grid.size - 2)
        pos -= i
        return i, pos
    else:
        i = np.clip(np.searchsorted(grid, xc, side="right") - 1, 0, grid.size - 2)
    u = (xc - grid[i]) / (grid[i + 1] - grid[i])
    return i, u


def _scalar_bracket(grid: list[float], x: float) -> int:
    """Cell index i (0..n-2) with grid[i] <= x < grid[i+1], clamped; bisection on a Python list."""
    lo, hi = 0, len(grid) - 2
    if x <= grid[0]:
        return 0
    if x >= grid[-1]:
        return hi
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if grid[mid] <= x:
            lo = mid
        else:
            hi = mid - 1
    return lo


def _grid_axes(data: np.ndarray, line_of: list[int], src: str) -> tuple[np.ndarray, np.ndarray]:
    """The speed and torque axes of a map file's rows (speed, torque, loss) in file order, checked: rows by
    speed, then torque; the same torques at every speed. Errors name the file and the line."""
    n = data.shape[0]
    if n == 0:
        raise TwinInputError(f"{src}: no grid rows after the header")
    s, t = data[:, 0].tolist(), data[:, 1].tolist()  # floats: messages print 10.0, not np.float64(10.0)
    sa, ta = data[:, 0], data[:, 1]
    back = np.flatnonzero(sa[1:] < sa[:-1])
    if back.size:
        k = int(back[0]) + 1
        raise TwinInputError(f"{src}: line {line_of[k]}: speed {s[k]!r} rad/s after {s[k - 1]!r} rad/s: the "
                             "speed axis must increase (rows ordered by speed, then torque)")
    starts = np.concatenate([[0], np.flatnonzero(sa[1:] != sa[:-1]) + 1])
    same = np.ones(n, dtype=bool)
    same[starts] = False  # rows that continue the speed of the row before
    bad = np.flatnonzero(same[1:] & (ta[1:] <= ta[:-1])) + 1
    if bad.size:
        k = int(bad[0])
        what = ("duplicate row" if t[k] == t[k - 1] else
                f"torque {t[k]!r} N m after {t[k - 1]!r} N m: the torque axis must increase within each speed;")
        raise TwinInputError(f"{src}: line {line_of[k]}: {what} at speed {s[k]!r} rad/s, torque {t[k]!r} N m")
    speeds = sa[starts]
    ends = np.append(starts[1:], n)
    torques = ta[starts[0]:ends[0]]
    first = t[:ends[0]]
    for a, b in zip(starts[1:].tolist(), ends[1:].tolist()):
        row = t[a:b]
        if row == first:
            continue
        m = min(len(row), len(first))
        j = next((k for k in range(m) if row[k] != first[k]), m)
        if j < m:
            raise TwinInputError(f"{src}: line {line_of[a + j]}: incomplete grid: speed {s[a]!r} rad/s has torque "
                                 f"{row[j]!r} N m where speed {s[0]!r} rad/s has {first[j]!r} N m")
        if len(row) < len(first):
            raise TwinInputError(f"{src}: line {line_of[b - 1]}: incomplete grid: no row for speed {s[a]!r} rad/s, "
                                 f"torque {first[j]!r} N m")
        raise TwinInputError(f"{src}: line {line_of[a + j]}: incomplete grid: speed {s[a]!r} rad/s has torque "
                             f"{row[j]!r} N m, which speed {s[0]!r} rad/s has not")
    if speeds.size < 2 or torques.size < 2:
        raise TwinInputError(f"{src}: the grid needs at least 2 speeds and at least 2 torques, got "
                             f"{speeds.size} x {torques.size}")
    return speeds, torques


@dataclass(frozen=True, eq=False)
class MotorMap:
    """Rectangular loss map of the drive: loss [W] on a speed x torque grid, both quadrants.

    Attributes:
        speed_rad_s: Shaft-speed grid [rad/s], 1-D, strictly increasing, starting at 0.
        torque_nm: Shaft-torque grid [N m], 1-D, strictly increasing, spanning negative
            (generating) to positive (motoring) values.
        loss_grid_w: Total drive loss at the grid nodes [W], >= 0, shape
            ``(speed_rad_s.size, torque_nm.size)``; ``loss_grid_w[i, j]`` belongs to
            ``(speed_rad_s[i], torque_nm[j])``. (Named ``loss_w`` in the CSV; the method
            :meth:`loss_w` interpolates it.)
        source: Where the map came from (file path or description); used in error messages.

    Raises:
        TwinInputError: On construction, if the grid is invalid (see :meth:`from_csv`).
    """

    speed_rad_s: np.ndarray
    torque_nm: np.ndarray
    loss_grid_w: np.ndarray
    source: str = field(default="MotorMap")

    def __post_init__(self) -> None:
        """Convert to read-only float arrays and validate the grid."""
        arrays = {}
        for name in ("speed_rad_s", "torque_nm", "loss_grid_w"):
            arr = np.array(getattr(self, name), dtype=float)  # a private copy
            arr.setflags(write=False)
            arrays[name] = arr
            object.__setattr__(self, name, arr)
        _validate_grid(arrays["speed_rad_s"], arrays["torque_nm"], arrays["loss_grid_w"], self.source)

    # ---- construction ------------------------------------------------------------------------

    @classmethod
    def from_model(
        cls,
        params: MotorLossModel,
        speed_rad_s: np.ndarray,
        torque_nm: np.ndarray,
    ) -> MotorMap:
        """Build a map by evaluating :func:`induction_loss_w` at every grid node.

        Args:
            params: Loss-model coefficients.
            speed_rad_s: Speed grid [rad/s], 1-D, strictly increasing, from 0.
            torque_nm: Torque grid [N m], 1-D, strictly increasing, spanning negative to positive.

        Returns:
            The map; ``loss_grid_w[i, j] = induction_loss_w(speed_rad_s[i], torque_nm[j], params)``.
        """
        s = np.asarray(speed_rad_s, dtype=float)
        t = np.asarray(torque_nm, dtype=float)
        loss = induction_loss_w(s[:, np.newaxis], t[np.newaxis, :], params)
        return cls(s, t, np.asarray(loss), source="induction loss model")

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> MotorMap:
        """Read a long-format loss-map CSV.

        Format: lines starting with ``#`` and blank lines are ignored; the first other line is
        the header, which must contain the columns ``speed_rad_s``, ``torque_nm`` and ``loss_w``
        (any order, extra columns ignored); then one row per grid node, ordered by speed and,
        within one speed, by torque (as :meth:`to_csv` writes them), so that both axes can be read
        off the file and checked as they go. Together the rows must form a complete rectangular
        grid: every speed has the same torques, each node once; at least 2 speeds and 2 torques;
        speeds from 0 and torques on both sides of 0 (the generating and the motoring quadrant).
        A loss below 0 would be an efficiency above 1 and is refused. The file and its grid are
        held to ``twin.limits.MAX_MAP_FILE_BYTES`` and ``MAX_MAP_NODES``.

        Args:
            path: CSV file.

        Returns:
            The map, with ``source`` set to the path.

        Raises:
            TwinInputError: One-line message naming the file and the line or cell: file not found,
                unreadable or over the size limits, no header, missing column, wrong field count,
                non-numeric or non-finite value, negative loss (efficiency outside (0, 1]), an axis
                that does not increase, a duplicate or missing node, a missing quadrant, too few
                grid points.
        """
        from twin.limits import MAX_MAP_FILE_BYTES, MAX_MAP_NODES

        src = str(path)
        try:
            size = Path(path).stat().st_size
        except FileNotFoundError:
            raise TwinInputError(f"{src}: motor map file not found") from None
        except OSError as exc:
            raise TwinInputError(f"{src}: cannot read motor map file ({exc})") from None
        if size > MAX_MAP_FILE_BYTES:
            raise TwinInputError(f"{src}: motor map file of {size} bytes, more than the limit of "
                                 f"{MAX_MAP_FILE_BYTES} (twin.limits.MAX_MAP_FILE_BYTES)")
        try:
            text = Path(path).read_text(encoding="utf-8")
        except FileNotFoundError:
            raise TwinInputError(f"{src}: motor map file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise TwinInputError(f"{src}: cannot read motor map file ({exc})") from None

        header: list[str] | None = None
        cols: list[int] = []
        rows: list[tuple[float, float, float]] = []
        line_of: list[int] = []
        for line_no, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            fields = [f.strip() for f in line.split(",")]
            if header is None:
                header = fields
                missing = [c for c in _MAP_COLUMNS if c not in header]
                if missing:
                    raise TwinInputError(
                        f"{src}: missing column {', '.join(repr(c) for c in missing)} in header "
                        f"{','.join(header)!r}; expected {','.join(_MAP_COLUMNS)}"
                    )
                cols = [header.index(c) for c in _MAP_COLUMNS]
                continue
            if len(rows) >= MAX_MAP_NODES:
                raise TwinInputError(f"{src}: line {line_no}: more than {MAX_MAP_NODES} grid nodes, the limit "
                                     "(twin.limits.MAX_MAP_NODES)")
            if len(fields) != len(header):
                raise TwinInputError(f"{src}: line {line_no}: expected {len(header)} fields, got {len(fields)}")
            values = []
            for name, col in zip(_MAP_COLUMNS, cols, strict=True):
                try:
                    value = float(fields[col])
                except ValueError:
                    raise TwinInputError(
                        f"{src}: line {line_no}: non-numeric value {fields[col]!r} in column {name!r}"
                    ) from None
                if not math.isfinite(value):
                    raise TwinInputError(
                        f"{src}: line {line_no}: non-finite value {fields[col]!r} (NaN or inf) in column {name!r}"
                    )
                values.append(value)
            if values[2] < 0.0:
                p_w = values[0] * values[1]
                eta = (f"an efficiency of {p_w / (p_w + values[2]):.4g}" if p_w > 0.0 and p_w + values[2] > 0.0
                       else "an efficiency above 1" if p_w != 0.0 else "power out of nothing")
                raise TwinInputError(
                    f"{src}: line {line_no}: speed {values[0]!r} rad/s, torque {values[1]!r} N m: negative loss_w "
                    f"{values[2]!r} W ({eta}, outside (0, 1]); losses must be >= 0")
            rows.append((values[0], values[1], values[2]))
            line_of.append(line_no)
        if header is None:
            raise TwinInputError(f"{src}: no header line; expected {','.join(_MAP_COLUMNS)}")
        data = np.array(rows, dtype=float).reshape(-1, 3)
        speeds, torques = _grid_axes(data, line_of, src)
        loss = data[:, 2].reshape(speeds.size, torques.size)
        return cls(speeds, torques, loss, source=src)

    def to_csv(self, path: str | os.PathLike[str], comment: str = "") -> None:
        """Write the map as long-format CSV, atomically (temporary file + ``os.replace``).

        Rows are ordered by speed, then torque; values use Python's shortest round-trip float
        repr, so :meth:`from_csv` gives back exactly the same arrays.

        Args:
            path: Destination file; its folder must exist.
            comment: Text written first, each line prefixed with ``# `` (provenance).
        """
        dest = Path(path)
        lines = [f"# {c}".rstrip() for c in comment.splitlines()] if comment else []
        lines.append(",".join(_MAP_COLUMNS))
        for i, s in enumerate(self.speed_rad_s):
            s_txt = repr(float(s))
            for j, t in enumerate(self.torque_nm):
                lines.append(f"{s_txt},{float(t)!r},{float(self.loss_grid_w[i, j])!r}")
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                fh.write("\n".join(lines) + "\n")
            os.chmod(tmp, 0o644)  # mkstemp makes it 0600; a data file is world-readable
            os.replace(tmp, dest)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    # ---- evaluation --------------------------------------------------------------------------

    def loss_w(self, speed_rad_s: np.ndarray | float, torque_nm: np.ndarray | float) -> np.ndarray | float:
        """Drive loss by bilinear interpolation on the grid, clamped to the grid edges.

        Equation, on the cell ``[s_i, s_i+1] x [t_j, t_j+1]`` holding the (clamped) point, with
        ``u = (w - s_i)/(s_i+1 - s_i)`` and ``v = (T - t_j)/(t_j+1 - t_j)``::

            L = (1-u)(1-v) L[i,j] + u(1-v) L[i+1,j] + (1-u) v L[i,j+1] + u v L[i+1,j+1]

        Negative speeds use point symmetry of the machine, ``L(omega, T) = L(|omega|,
        sign(omega) T)`` (reverse motoring looks like forward motoring). Points outside the grid
        take the value at the nearest edge. Vectorised: one ``np.searchsorted`` per axis.
        Source: the grid (normally ``models/van/motor_map.csv``, from :func:`induction_loss_w`).

        Args:
            speed_rad_s: Shaft speed omega [rad/s].
            torque_nm: Shaft torque T [N m] (+ motoring for omega > 0).

        Returns:
            Loss [W] >= 0, broadcast shape of the inputs (a float for scalar inputs).
        """
        w = np.asarray(speed_rad_s, dtype=float)
        t = np.asarray(torque_nm, dtype=float)
        if w.shape != t.shape:
            w, t = np.broadcast_arrays(w, t)
        if w.size and float(w.min()) < 0.0:
            t = np.where(w < 0.0, -t, t)
            w = np.abs(w)
        steps = self._grid_steps
        i, u = _bracket(self.speed_rad_s, w, steps[0])
        j, v = _bracket(self.torque_nm, t, steps[1])
        flat = self.loss_grid_w.reshape(-1)  # node (i, j) at i * n_t + j: one gather per corner
        n_t = self.torque_nm.size
        k = i * n_t
        k += j
        lo = flat.take(k)
        lo *= 1.0 - v
        lo += v * flat.take(k + 1)
        k += n_t
        hi = flat.take(k)
        hi *= 1.0 - v
        hi += v * flat.take(k + 1)
        lo *= 1.0 - u
        lo += u * hi
        return lo if lo.ndim else float(lo)

    def generating_torque_for_power_nm(self, speed_rad_s: np.ndarray, power_w: np.ndarray,
                                       torque_from_nm: np.ndarray) -> np.ndarray:
        """The generating torque, between ``torque_from_nm`` (< 0) and 0, at which the electrical power
        P(T) = T w + L(w, T) rises to ``power_w`` (the charge a battery accepts, regeneration cut back).

        At a fixed speed the bilinear map is linear in T between torque nodes, so P(T) is piecewise
        linear and the inverse is exact: walking up from ``torque_from_nm``, the first torque node with
        P >= ``power_w`` bounds the segment that holds the crossing. P(0) = L(w, 0) >= 0, so for a
        target in [P(torque_from_nm), 0] the crossing exists. Speeds w >= 0 (forward driving).

        Args:
            speed_rad_s: Shaft speed w >= 0 [rad/s], 1-D.
            power_w: Target electrical power [W] (<= 0: generating), same shape.
            torque_from_nm: The torque at which P is below the target (< 0) [N m], same shape.

        Returns:
            Torque [N m] in [torque_from_nm, 0] with P(T) = power_w (to rounding).
        """
        w = np.asarray(speed_rad_s, dtype=float)
        target = np.asarray(power_w, dtype=float)
        t0 = np.asarray(torque_from_nm, dtype=float)
        if w.size == 0:
            return t0.copy()
        i, u = _bracket(self.speed_rad_s, w, self._grid_steps[0])
        grid = self.loss_grid_w
        nodes = self.torque_nm[None, :]
        p_nodes = (1.0 - u)[:, None] * grid[i] + u[:, None] * grid[i + 1] + nodes * w[:, None]  # (m, n_t)
        p_from = t0 * w + self.loss_w(w, t0)
        above = (nodes > t0[:, None]) & (nodes <= 0.0) & (p_nodes >= target[:, None])
        j = np.argmax(above, axis=1)  # first node past the crossing
        rows = np.arange(w.size)
        t_hi, p_hi = self.torque_nm[j], p_nodes[rows, j]
        prev_ok = (j > 0) & (self.torque_nm[np.maximum(j - 1, 0)] > t0)
        t_lo = np.where(prev_ok, self.torque_nm[np.maximum(j - 1, 0)], t0)
        p_lo = np.where(prev_ok, p_nodes[rows, np.maximum(j - 1, 0)], p_from)
        span = p_hi - p_lo
        frac = np.divide(target - p_lo, span, out=np.zeros_like(span), where=span > 0.0)
        return t_lo + np.minimum(np.maximum(frac, 0.0), 1.0) * (t_hi - t_lo)

    def loss_scalar_w(self, speed_rad_s: float, torque_nm: float) -> float:
        """`loss_w` for one point with plain floats (the time-stepping model calls it per step).

        The same bilinear interpolation and clamping as :meth:`loss_w`, without numpy overhead.
        """
        tab = self.__dict__.get("_scalar")
        if tab is None:
            tab = self._scalar_tables()
        s, t, g, ds, dtq, s0, s_end, t0, t_end, i_max, j_max = tab
        w = speed_rad_s
        tq = torque_nm
        if w < 0.0:
            w, tq = -w, -tq
        if ds is not None and dtq is not None:  # uniform grid: the cell by arithmetic
            i = int((w - s0) / ds)
            i = 0 if i < 0 else i_max if i > i_max else i
            j = int((tq - t0) / dtq)
            j = 0 if j < 0 else j_max if j > j_max else j
        else:
            i = _scalar_bracket(s, w)
            j = _scalar_bracket(t, tq)
        wc = s0 if w < s0 else s_end if w > s_end else w
        tc = t0 if tq < t0 else t_end if tq > t_end else tq
        u = (wc - s[i]) / (s[i + 1] - s[i])
        v = (tc - t[j]) / (t[j + 1] - t[j])
        row, row1 = g[i], g[i + 1]
        return (1.0 - u) * ((1.0 - v) * row[j] + v * row[j + 1]) + u * ((1.0 - v) * row1[j] + v * row1[j + 1])

    def _scalar_tables(self) -> tuple:
        """The grids as plain lists and their bounds, for `loss_scalar_w` (computed once)."""
        s, t = self._scalar_grid
        ds, dtq = self._grid_steps
        tab = (s, t, self._scalar_rows, ds, dtq, s[0], s[-1], t[0], t[-1], len(s) - 2, len(t) - 2)
        object.__setattr__(self, "_scalar", tab)
        return tab

    @property
    def _scalar_grid(self) -> tuple[list[float], list[float]]:
        cached = self.__dict__.get("_sg")
        if cached is None:
            cached = (self.speed_rad_s.tolist(), self.torque_nm.tolist())
            object.__setattr__(self, "_sg", cached)
        return cached

    @property
    def _grid_steps(self) -> tuple[float | None, float | None]:
        """The spacing of the speed and torque grids (None where not uniform), computed once."""
        cached = self.__dict__.get("_ss")
        if cached is None:
            cached = (_uniform_step(self.speed_rad_s), _uniform_step(self.torque_nm))
            object.__setattr__(self, "_ss", cached)
        return cached

    @property
    def _scalar_rows(self) -> list[list[float]]:
        cached = self.__dict__.get("_sr")
        if cached is None:
            cached = self.loss_grid_w.tolist()
            object.__setattr__(self, "_sr", cached)
        return cached

    def electrical_power_w(
        self, speed_rad_s: np.ndarray | float, torque_nm: np.ndarray | float
    ) -> np.ndarray | float:
        """DC-bus power of the drive, ``P_elec = T*omega + P_loss`` [W].

        Positive when drawing from the battery (motoring, or small regenerative torque that does
        not cover the losses), negative when returning power.

        Args:
            speed_rad_s: Shaft speed omega [rad/s].
            torque_nm: Shaft torque T [N m].

        Returns:
            P_elec [W], broadcast shape of the inputs (a float for scalar inputs).
        """
        w = np.asarray(speed_rad_s, dtype=float)
        t = np.asarray(torque_nm, dtype=float)
        out = t * w + np.asarray(self.loss_w(w, t))
        return out if out.ndim else float(out)

    def efficiency(self, speed_rad_s: np.ndarray | float, torque_nm: np.ndarray | float) -> np.ndarray | float:
        """Drive efficiency, for plotting and reporting (the models use the loss directly).

        Equation, with ``P = T*omega`` and ``L`` the interpolated loss::

            eta = P / (P + L)              motoring   (P > 0)
            eta = max(0, (|P| - L) / |P|)  generating (P < 0): share of shaft power reaching the bus
            eta = NaN                      P = 0

        Source: the definitions of motoring and regenerating efficiency; loss from :meth:`loss_w`.

        Args:
            speed_rad_s: Shaft speed omega [rad/s].
            torque_nm: Shaft torque T [N m].

        Returns:
            eta in [0, 1] or NaN [-], broadcast shape of the inputs (a float for scalar inputs).
        """
        w = np.asarray(speed_rad_s, dtype=float)
        t = np.asarray(torque_nm, dtype=float)
        p_w = t * w
        loss = np.asarray(self.loss_w(w, t))
        p_abs = np.abs(p_w)
        with np.errstate(divide="ignore", invalid="ignore"):
            motoring = p_w / (p_w + loss)
            generating = np.maximum(0.0, (p_abs - loss) / p_abs)
        out = np.where(p_w > 0.0, motoring, np.where(p_w < 0.0, generating, np.nan))
        return out if out.ndim else float(out)


def loss_map_from_model(params: MotorLossModel, grid: MotorMapGrid) -> MotorMap:
    """The loss map of the model on an even grid: speeds 0..max, torques -max..+max.

    The one grid rule for both the shipped CSV (``models/van/make_motor_map.py``) and the in-memory
    map of ``motor.loss_source: model``, so the two agree node for node.

    Args:
        params: Loss-model coefficients.
        grid: Grid extent and number of points per axis.

    Returns:
        ``MotorMap.from_model(params, linspace(0, speed_max, n_speed), linspace(-torque_max, torque_max, n_torque))``.
    """
    speeds = np.linspace(0.0, grid.speed_max_rad_s, grid.speed_points)
    torques = np.linspace(-grid.torque_max_nm, grid.torque_max_nm, grid.torque_points)
    return MotorMap.from_model(params, speeds, torques)
