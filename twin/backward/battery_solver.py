"""The battery over whole power profiles at once: the backward model's solver for the pack.

:func:`simulate_power_profile` gives the response of the pack (:mod:`twin.physics.battery`) to whole
terminal-power profiles, or batches of them, without a Python loop over samples: a fixed-point
iteration over the causal chain E(it, i*) -> current -> limits -> Coulomb count -> filtered current,
each link a vectorised pass (the cumulative Coulomb count with a running SOC clamp, the exact
first-order lag :func:`first_order_lag`). It evaluates the pack's equations from
:mod:`twin.physics.battery` and converges to what :func:`~twin.physics.battery.battery_step` gives
step by step; rows where the iteration cannot settle are finished with that step model.

This is execution machinery, not physics: it holds no equation of its own, which is why it lives
beside the backward model rather than in :mod:`twin.physics`.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from twin.errors import TwinInputError
from twin.physics.battery import (
    _ARRAY,
    _FLOAT,
    BatteryState,
    StepFlags,
    TremblayParams,
    battery_step,
    coulomb_step,
    extracted_charge_ah,
    state_of_charge,
)
from twin.units import AS_TO_AH

if TYPE_CHECKING:
    from twin.config import Battery

__all__ = ["first_order_lag", "simulate_power_profile"]

_MIN = np.minimum.reduce
_MAX = np.maximum.reduce

_LAG_LOG_SPAN = 200.0
"""Largest decay exponent sum(dt/tau) inside one block of :func:`first_order_lag`.

The block weights reach e^200 = 7e86 (inputs up to ~1e220 stay finite); the relative rounding
error of the weights' ratio e^-(Lambda_m - Lambda_k) is about 2 eps 200 = 1e-13."""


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
    if n_blocks == 1:  # the start term e^-Lambda_0 y_start joins the sum at the first sample
        s_cum[:, 0, 0] += a_list[0] * start
    np.add.accumulate(s_cum, axis=-1, out=s_cum)
    if n_blocks > 1 and n_rows == 1:  # carry the start values across the blocks
        s_end = s_cum[0, :, -1].tolist()
        y_start = float(start[0])
        offsets = [0.0] * n_blocks
        for b in range(n_blocks):
            offsets[b] = a_list[b] * y_start
            y_start = down_last[b] * (s_end[b] + offsets[b])
        s_cum += np.array(offsets)[None, :, None]
    elif n_blocks > 1:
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

    Computes the recurrence of :func:`~twin.physics.battery.filter_step`,
    ``y_n = y_{n-1} + (1 - exp(-dt_n / tau)) (x_n - y_{n-1})`` with ``y_{-1} = y0``, along the LAST
    axis of ``x``: the exact zero-order-hold response, ``y_n`` the output at the end of step n.

    Method: with ``Lambda_m = sum_{j<=m} dt_j / tau`` counted from the start of a block, the
    solution is ``y_m = e^-Lambda_m y_start + sum_{k<=m} alpha_k x_k e^-(Lambda_m - Lambda_k)``:
    a cumulative sum of ``alpha_k x_k e^(Lambda_k - Lambda_0)`` scaled back by
    ``e^-(Lambda_m - Lambda_0)``. The samples are cut into equal blocks in which
    ``Lambda_m - Lambda_0`` stays below 200 (weights up to e^200 = 7e86, relative error about
    1e-13; inputs must stay below ~1e220 in magnitude), all blocks are solved at once from a
    zero start, and the start values are then carried across the (few) blocks by a short loop
    over blocks.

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


def _soc_clamp_sequential(
    current_a: np.ndarray, h_h: np.ndarray, it0_ah: np.ndarray, it_floor_ah: float, it_ceil_ah: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both SOC limits by :func:`~twin.physics.battery.coulomb_step` in a loop over samples (rare).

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
        for k, (i, h) in enumerate(zip(current_a[row].tolist(), h_list)):
            it, i_out[row, k], clamped[row, k] = coulomb_step(it, i, h, it_floor_ah, it_ceil_ah)
            it_out[row, k] = it
    return it_out, i_out, clamped


def simulate_power_profile(
    power_w: np.ndarray,
    dt_s: np.ndarray | float,
    p: TremblayParams,
    limits: Battery,
    soc0: np.ndarray | float,
    n_iter: int = 3,
    i_filt0_a: np.ndarray | float = 0.0,
) -> dict[str, np.ndarray]:
    """Battery response to whole terminal-power profiles (backward model), vectorised.

    The same equations, order and limits as :func:`~twin.physics.battery.battery_step`, solved over
    whole profiles at once. Because E_n depends on it_n and i*_n, which depend on the earlier
    currents, the solve is a fixed-point iteration:

    1. E from ``soc0`` and the initial filtered current ``i_filt0_a`` on every sample;
    2. currents from power, then the current and voltage limits;
    3. ``it`` by a cumulative sum, with the SOC limit ``soc_max`` as a running clamp (a
       Skorokhod reflection: ``it_{n+1} = max(it_n + d_n, it_floor)`` equals
       ``c_n + max(0, max_{k<=n}(it_floor - c_k))`` for the unclamped sum ``c``); where the
       reflection grows, the charge current is cut to what fills the pack exactly. Rows that
       would also pass ``soc_min`` are clamped on both sides by a loop over their samples;
    4. ``i*`` by :func:`first_order_lag`;
    5. E from the new (it, i*) and back to 2; ``n_iter`` passes of 2-4 in all.

    Convention: ``it_n`` and ``i*_n`` are the values at the START of sample n (after samples
    0..n-1); E_n, i_n and V_n hold over the sample and ``it_{n+1} = it_n + i_n dt_n / 3600``, the
    order of the step model. The dependence is causal, so the error of the k-th iterate falls
    roughly like (cT)^k / k! (``last_change_rel`` reports the last change). ``it_ah``, ``soc`` and
    ``i_filt_a`` are computed from the returned currents (the Coulomb count is exact); ``e_v`` and
    ``voltage_v`` use the state of the previous iterate.

    Near empty, where the cut-off voltage binds and E(it) is very steep, the iteration does not
    settle. With ``n_iter >= 3``, a row whose ``last_change_rel`` exceeds 1e-2 is finished by the
    step model from its first sample whose current still changed by more than 1e-6 of its largest
    current (``sequential_from`` tells where). Long profiles (range tests) are best solved in
    segments, chaining ``soc_final`` and ``i_filt_final_a`` into ``soc0`` and ``i_filt0_a``.

    Args:
        power_w: Requested terminal power P [W], positive = discharge; shape (n_samples,) or
            (n_runs, n_samples) (any leading shape).
        dt_s: Step length [s] > 0: scalar or an array of shape (n_samples,).
        p: Model constants.
        limits: The pack's parameters (:class:`twin.config.Battery`): its operating limits.
        soc0: Initial SOC [-] in [soc_min, soc_max]; scalar or shape ``power_w.shape[:-1]``.
        n_iter: Number of fixed-point passes, >= 1.
        i_filt0_a: Initial filtered current [A]; scalar or shape ``power_w.shape[:-1]``.

    Returns:
        Dict of arrays of the shape of ``power_w`` unless noted (views of one shared buffer):

        * ``current_a`` i [A], ``voltage_v`` V = E - R i [V], ``e_v`` E [V];
        * ``it_ah`` it at the start of each sample [Ah], ``soc`` = 1 - it_ah / Q [-];
        * ``i_filt_a`` i* at the start of each sample [A];
        * ``loss_w`` = R i^2, ``terminal_power_w`` = V i, ``internal_power_w`` = E i [W];
          ``internal_power_w`` is computed as ``terminal_power_w + loss_w``, so the energy
          identity holds bit for bit;
        * booleans ``feasible`` (P <= E^2 / 4R), ``over_current``, ``under_voltage``,
          ``over_voltage``, ``soc_limit`` (which limit bound, as in
          :class:`~twin.physics.battery.StepFlags`);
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
        h: float | np.ndarray = dt_f * AS_TO_AH
        c: float | np.ndarray = dt_f / p.tau_s if p.tau_s > 0.0 else 0.0
    else:
        if dt.shape != (n,):
            raise TwinInputError(f"{where}: dt_s must be a scalar or have shape ({n},), got {dt.shape}")
        if not (np.all(np.isfinite(dt)) and float(_MIN(dt, axis=None)) > 0.0):
            raise TwinInputError(f"{where}: dt_s must be positive and finite")
        h = dt * AS_TO_AH
        c = dt / p.tau_s if p.tau_s > 0.0 else dt * 0.0

    q = p.q_ah
    it_floor = extracted_charge_ah(limits.soc_max, q)
    it_ceil = extracted_charge_ah(limits.soc_min, q)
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
        it0.fill(min(max(extracted_charge_ah(soc_f, q), it_floor), it_ceil))
    else:
        soc_rows = np.broadcast_to(soc_arr, lead).reshape(-1)
        if np.any(soc_rows > limits.soc_max + tol) or np.any(soc_rows < limits.soc_min - tol):
            raise TwinInputError(
                f"{where}: soc0 must lie in [soc_min, soc_max] = [{limits.soc_min}, {limits.soc_max}]"
            )
        it0 = np.clip(extracted_charge_ah(soc_rows, q), it_floor, it_ceil)
    ifl_arr = np.asarray(i_filt0_a, dtype=float)
    if ifl_arr.ndim == 0:
        ifl0 = np.empty(n_rows)
        ifl0.fill(float(ifl_arr))
    else:
        ifl0 = np.broadcast_to(ifl_arr, lead).reshape(-1).astype(float)

    # Outputs, carved from one allocation.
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
    work = np.empty((2, min(chunk, n_rows), n))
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
    result["soc_final"] = state_of_charge(it_final, q).reshape(lead)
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
    limits: Battery,
    it_buf: np.ndarray,
    ifl_buf: np.ndarray,
    e: np.ndarray,
    i: np.ndarray,
    flags: dict[str, np.ndarray],
) -> None:
    """Recompute samples ``start..n-1`` of one row with the step model (in place)."""
    n = power.shape[-1]
    dt_all = np.broadcast_to(np.asarray(h_s, dtype=float) / AS_TO_AH, (n,))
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
    limits: Battery,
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
        limits: The pack's parameters (operating limits).
        n_iter: Number of iterations.
        it_buf: Shape (m, n + 1); column 0 holds it_0 on entry; filled with it_0..it_n [Ah].
        ifl_buf: Shape (m, n + 1); column 0 holds i*_0 on entry; filled with i*_0..i*_n [A].
        out: Float outputs (shape (m, n) views), see :func:`simulate_power_profile`.
        flags: Boolean outputs (shape (m, n) views, all False on entry).
        change: Shape (m,): ``last_change_rel``.
        tail_start: Shape (m,) int: first sample of the sequential tail (n: none).
        work: Scratch, shape (2, m, n).
    """
    eq = _ARRAY
    q = p.q_ah
    r = p.r_ohm
    i_dis_max = limits.max_discharge_current_a
    i_chg_max = limits.max_charge_current_a
    it_floor = extracted_charge_ah(limits.soc_max, q)
    it_ceil = extracted_charge_ah(limits.soc_min, q)
    n_samples = power.shape[-1]
    it0 = it_buf[:, 0].copy()
    ifl0 = ifl_buf[:, 0].copy()
    it_start = it_buf[:, :-1]
    it_end = it_buf[:, 1:]
    ifl_start = ifl_buf[:, :-1]
    tmp, i_prev = work

    over_current = under_voltage = over_voltage = soc_limit = infeasible = None
    for k in range(n_iter):
        last = k == n_iter - 1
        if last and k > 0:
            np.copyto(i_prev, i)
        # Each array is dropped as soon as it is used (here the previous pass's E and i): with fewer
        # block-sized temporaries alive at once the heap does not grow past what the allocator hands
        # back to the system after each call, and refills with page faults (docs/PERFORMANCE.md).
        e = i = None
        # 1. E (eq. 9/10) from the state at the start of each sample.
        if k == 0:  # every sample starts from the initial state: E is constant along each row
            if it0.shape[0] <= 32:  # few rows: the float instance of the same equation is cheaper
                e_rows = np.array([_FLOAT.ocv(a, b, p) for a, b in zip(it0.tolist(), ifl0.tolist())])
            else:
                e_rows = eq.ocv(it0, ifl0, p)
            e = e_rows[:, None]  # broadcast along the row
            e_min = float(_MIN(e_rows, axis=None))
        else:
            e = eq.ocv(it_start, ifl_start, p)
            e_min = float(_MIN(e, axis=None))
        # 2. Current from power, then the current limits and the voltage window (each only reduces
        # |i|, never reverses it). The flags are only recorded on the last pass.
        i, disc = eq.current_from_power(power, e, r)
        infeasible = disc < 0.0 if last else None
        del disc
        over_current = under_voltage = over_voltage = None
        i_max = float(_MAX(i, axis=None))
        i_min = float(_MIN(i, axis=None))
        if i_max > i_dis_max or i_min < -i_chg_max:
            if last:
                over_current = i > i_dis_max
                over_current |= i < -i_chg_max
            np.minimum(i, i_dis_max, out=i)
            np.maximum(i, -i_chg_max, out=i)
        # V = E - R i >= min(E) - R max(i): the under-voltage cap can only bind below the cut-off,
        # the over-voltage cap only on charging samples.
        if e_min - r * min(i_max, i_dis_max) < limits.min_voltage_v:
            cap = eq.discharge_cap(e, p, limits)
            if last:
                under_voltage = i > cap
            np.minimum(i, cap, out=i)
            del cap
        if i_min < 0.0:
            cap = eq.charge_cap(e, p, limits)
            if last:
                over_voltage = i < cap
            np.maximum(i, cap, out=i)
            del cap
        # 3. Coulomb count it_{n+1} = it_n + i_n h_n, then the SOC limits.
        np.multiply(i, h, out=tmp)
        tmp[:, 0] += it0
        np.add.accumulate(tmp, axis=-1, out=it_end)
        soc_limit = None
        i_raw = None
        if float(_MIN(it_end, axis=None)) < it_floor:
            # Reflection at it_floor: it = c + max(0, running max of (it_floor - c)), c the
            # unclamped count. Where the reflection grows, the pack is full at the end of the
            # sample: it_{n+1} = it_floor and i_n = (it_floor - it_n) / h_n, as in coulomb_step.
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
        if float(_MAX(it_end, axis=None)) > it_ceil:
            # Rare: the pack reaches soc_min too. Those rows are clamped on both sides by the step
            # loop, from the currents before the reflection.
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
        # 4. Filtered current i*: the exact lag (its value after sample n starts sample n + 1).
        if p.tau_s > 0.0:
            _lag_into(i, c, ifl0, ifl_buf[:, 1:], tmp)
        else:
            ifl_buf[:, 1:] = i
    out["e_v"][...] = e
    e = out["e_v"]
    out["current_a"][...] = i
    i = out["current_a"]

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
    out["soc"][...] = state_of_charge(it_start, q)
