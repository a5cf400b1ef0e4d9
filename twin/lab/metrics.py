"""Drive-quality metrics: SAE J2951 indices, the GTR 15 pass criteria and the speed-trace tolerance band.

Pure numpy (no MuJoCo, no pandas), so the backward and forward models and the report share one
implementation. Speeds are m/s on input; the speed-error figures (RMSSE, band deviations) are reported in
km/h, the unit the regulations use.

Sources (see `standards.md` section 4):

* SAE J2951 as coded in EPA's public `REVS_SAEJ2951.m` (the SAE text itself was not read).
* UN GTR No. 15 Annex 7 §7.3 for the IWR and RMSSE pass limits.
* GTR 15 Annex 6 §1.2.6.6 (2013 draft) for the ±2 km/h / ±1 s band and the excursion counting rule.
"""

from __future__ import annotations

import math

import numpy as np

from twin.errors import TwinInputError
from twin.units import MPS_TO_KPH

J2951_DT_S = 0.1
"""Sample period of the J2951 pre-processing grid (10 Hz)."""

J2951_ZERO_SPEED_MPS = 0.03
"""Smoothed speeds at or below this are set to zero."""

J2951_MASS_FACTOR = 1.015
"""Effective mass M_e = 1.015·ETW (rotating-inertia allowance used by J2951)."""

GTR15_IWR_LOW_PCT = -2.0
GTR15_IWR_HIGH_PCT = 4.0
GTR15_RMSSE_LIMITS_KMH = (0.8, 1.3)
"""The two RMSSE limits GTR 15 Annex 7 §7.3 lets a Contracting Party choose from."""


# --------------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------------
def _as_trace(name: str, values: object, n_expected: int | None = None) -> np.ndarray:
    """Return `values` as a finite 1-D float array, or raise TwinInputError naming `name`."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise TwinInputError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if n_expected is not None and arr.size != n_expected:
        raise TwinInputError(f"{name} must have the same length as time_s ({n_expected}), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise TwinInputError(f"{name} must be finite, got {arr[bad]} at index {bad}")
    return arr


def _as_time(time_s: object, min_samples: int = 2) -> np.ndarray:
    """Return `time_s` as a strictly increasing finite 1-D float array."""
    t = _as_trace("time_s", time_s)
    if t.size < min_samples:
        raise TwinInputError(f"time_s needs at least {min_samples} samples, got {t.size}")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        bad = int(np.flatnonzero(steps <= 0.0)[0])
        raise TwinInputError(
            f"time_s must be strictly increasing, got {t[bad]} then {t[bad + 1]} at index {bad + 1}"
        )
    return t


def _finite_number(name: str, value: object, *, positive: bool = False, non_negative: bool = False) -> float:
    """Return `value` as a float, checking it is finite (and > 0 or >= 0 when asked)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TwinInputError(f"{name} must be a finite number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise TwinInputError(f"{name} must be a finite number, got {x}")
    if positive and not x > 0.0:
        raise TwinInputError(f"{name} must be > 0, got {x}")
    if non_negative and not x >= 0.0:
        raise TwinInputError(f"{name} must be >= 0, got {x}")
    return x


def _uniform_grid(t0_s: float, t1_s: float, step_s: float) -> np.ndarray:
    """Grid t0, t0 + step, ... up to t1 (inclusive within 1e-9 of a step); never past t1."""
    n = int(math.floor((t1_s - t0_s) / step_s + 1e-9)) + 1
    return t0_s + step_s * np.arange(n, dtype=float)


# --------------------------------------------------------------------------------------------------
# SAE J2951
# --------------------------------------------------------------------------------------------------
def _moving_average_5(v: np.ndarray, ends: str) -> np.ndarray:
    """Centred 5-point moving average.

    `ends="edge"` pads the trace with its first and last value (two each side), so a constant trace stays
    constant and every output sample is an average of 5 values. `ends="zero"` reproduces
    REVS_SAEJ2951.m, which leaves the first two and last two samples of each pass at zero.
    """
    if ends == "edge":
        p = np.pad(v, 2, mode="edge")
        return (p[:-4] + p[1:-3] + p[2:-2] + p[3:-1] + p[4:]) / 5.0
    out = np.zeros_like(v)
    if v.size >= 5:
        out[2:-2] = (v[:-4] + v[1:-3] + v[2:-2] + v[3:-1] + v[4:]) / 5.0
    return out


def _ratio_pct(driven: float, target: float) -> float:
    """(driven − target)/target·100, or NaN when the target value is zero."""
    if target == 0.0:
        return math.nan
    return (driven - target) / target * 100.0


def _j2951_trace_terms(
    v_mps: np.ndarray, f0_n: float, f1_n_per_mps: float, f2_n_per_mps2: float, mass_eff_kg: float
) -> tuple[float, float, float, float]:
    """CE, D, IW and ASC of one pre-processed (10 Hz, smoothed, zero-clamped) trace."""
    dt_s = J2951_DT_S
    accel_mps2 = np.zeros_like(v_mps)
    accel_mps2[1:-1] = (v_mps[2:] - v_mps[:-2]) / (2.0 * dt_s)
    # Distance increments d_i = V_i·Δt for i >= 1: the first sample opens the interval, as in the EPA
    # script (its distance loop starts at the second sample). A cruise at V for T s thus gives D = V·T.
    dist_m = v_mps * dt_s
    dist_m[0] = 0.0
    force_rl_n = f0_n + f1_n_per_mps * v_mps + f2_n_per_mps2 * v_mps * v_mps
    force_inertia_n = mass_eff_kg * accel_mps2
    ce_j = float(np.sum(np.maximum(force_rl_n + force_inertia_n, 0.0) * dist_m))
    d_m = float(np.sum(dist_m))
    iw_j = float(np.sum(np.maximum(force_inertia_n, 0.0) * dist_m))
    asc_mps = float(np.sum(np.abs(accel_mps2)) * dt_s)
    return ce_j, d_m, iw_j, asc_mps


def j2951_preprocess(
    time_s: object, speed_mps: object, *, ends: str = "edge"
) -> tuple[np.ndarray, np.ndarray]:
    """Apply the J2951 pre-processing to one speed trace.

    Steps: linear interpolation onto a 10 Hz grid starting at `time_s[0]` (the last grid point is the last
    multiple of 0.1 s not after `time_s[-1]`); two passes of a centred 5-point moving average; speeds
    ≤ 0.03 m/s set to zero.

    Args:
        time_s: Sample times [s], strictly increasing, any spacing.
        speed_mps: Speed at those times [m/s].
        ends: End handling of the moving average, `"edge"` (pad with the end values) or `"zero"` (EPA
            script: the two end samples of each pass are zero). See `j2951_metrics`.

    Returns:
        The 10 Hz grid times [s] and the processed speeds [m/s].

    Raises:
        TwinInputError: For non-finite, mismatched or non-increasing inputs, or an unknown `ends`.
    """
    if ends not in ("edge", "zero"):
        raise TwinInputError(f"ends must be 'edge' or 'zero', got {ends!r}")
    t = _as_time(time_s)
    v = _as_trace("speed_mps", speed_mps, t.size)
    grid_s = _uniform_grid(float(t[0]), float(t[-1]), J2951_DT_S)
    if grid_s.size < 3:
        raise TwinInputError(f"the trace must last at least 0.2 s for J2951, got {t[-1] - t[0]} s")
    v10 = np.interp(grid_s, t, v)
    v10 = _moving_average_5(_moving_average_5(v10, ends), ends)
    v10[v10 <= J2951_ZERO_SPEED_MPS] = 0.0
    return grid_s, v10


def j2951_metrics(
    time_s: object,
    speed_target_mps: object,
    speed_driven_mps: object,
    f0_n: float,
    f1_n_per_mps: float,
    f2_n_per_mps2: float,
    mass_kg: float,
    *,
    ends: str = "edge",
) -> dict[str, float]:
    """SAE J2951 drive-quality indices of a driven trace against its target (schedule) trace.

    Pre-processing, the same for both traces (`j2951_preprocess`): resample to 10 Hz by linear
    interpolation, smooth twice with a centred 5-point moving average, set speeds ≤ 0.03 m/s to zero. Then,
    per trace, with Δt = 0.1 s and M_e = 1.015·ETW (ETW = `mass_kg`):

    * a_i = (V_{i+1} − V_{i−1})/(2Δt), with a = 0 at the first and last sample;
    * d_i = V_i·Δt for every sample but the first (the EPA script's summation range);
    * F_RL,i = f0 + f1·V_i + f2·V_i², F_I,i = M_e·a_i;
    * CE = Σ max(F_RL,i + F_I,i, 0)·d_i, D = Σ d_i, IW = Σ max(F_I,i, 0)·d_i, ASC = Σ |a_i|·Δt.

    Ratings [%]: ER, DR, ASCR and IWR are (driven − target)/target·100 of CE, D, ASC and IW;
    EER = [1 − (1 + DR/100)/(1 + ER/100)]·100; RMSSE = √(mean((V_D − V_T)²)) over all grid samples, in km/h.
    A rating whose target value is zero (e.g. IWR of a pure cruise) is NaN.

    Ends of the moving average: the default `ends="edge"` pads each pass with the trace's first and last
    value, so a trace that does not start or end at rest (a phase cut out of a cycle, a cruise) is not
    pulled down to zero at its ends. `ends="zero"` reproduces REVS_SAEJ2951.m exactly, which leaves the two
    end samples of each pass at zero. For a trace that starts and ends with at least 0.5 s at rest both
    give the same numbers. One deliberate difference from the EPA script: it zeroes the target speed
    where the *driven* speed is ≤ 0.03 m/s (`Vt_mps(Vd_mps <= 0.03) = 0`); here each trace is clamped by
    its own speed, as standards.md §4.1 states ("applied the same way to both traces").

    Args:
        time_s: Common sample times of both traces [s], strictly increasing, any spacing.
        speed_target_mps: Target (schedule) speed V_T [m/s].
        speed_driven_mps: Driven (roll) speed V_D [m/s].
        f0_n: Road-load coefficient A [N].
        f1_n_per_mps: Road-load coefficient B [N/(m/s)].
        f2_n_per_mps2: Road-load coefficient C [N/(m/s)²].
        mass_kg: Equivalent test weight ETW [kg]; M_e = 1.015·ETW.
        ends: Moving-average end handling, `"edge"` (default) or `"zero"` (EPA script).

    Returns:
        Dict with ER_pct, DR_pct, EER_pct, ASCR_pct, IWR_pct, RMSSE_kmh and the intermediates CE_target_j,
        CE_driven_j, D_target_m, D_driven_m, IW_target_j, IW_driven_j, ASC_target_mps, ASC_driven_mps
        (ASC is a speed change, m/s), all plain floats.

    Raises:
        TwinInputError: For bad traces (non-finite, different lengths, time not increasing, shorter than
            0.2 s) or a non-finite road-load coefficient or a mass that is not > 0.
    """
    f0 = _finite_number("f0_n", f0_n)
    f1 = _finite_number("f1_n_per_mps", f1_n_per_mps)
    f2 = _finite_number("f2_n_per_mps2", f2_n_per_mps2)
    mass = _finite_number("mass_kg", mass_kg, positive=True)
    t = _as_time(time_s)
    v_t_raw = _as_trace("speed_target_mps", speed_target_mps, t.size)
    v_d_raw = _as_trace("speed_driven_mps", speed_driven_mps, t.size)
    _, v_t = j2951_preprocess(t, v_t_raw, ends=ends)
    _, v_d = j2951_preprocess(t, v_d_raw, ends=ends)

    mass_eff_kg = J2951_MASS_FACTOR * mass
    ce_t, d_t, iw_t, asc_t = _j2951_trace_terms(v_t, f0, f1, f2, mass_eff_kg)
    ce_d, d_d, iw_d, asc_d = _j2951_trace_terms(v_d, f0, f1, f2, mass_eff_kg)

    er_pct = _ratio_pct(ce_d, ce_t)
    dr_pct = _ratio_pct(d_d, d_t)
    if math.isnan(er_pct) or math.isnan(dr_pct) or er_pct == -100.0:
        eer_pct = math.nan
    else:
        eer_pct = (1.0 - (1.0 + dr_pct / 100.0) / (1.0 + er_pct / 100.0)) * 100.0
    rmsse_kmh = float(np.sqrt(np.mean((v_d - v_t) ** 2))) * MPS_TO_KPH

    return {
        "ER_pct": er_pct,
        "DR_pct": dr_pct,
        "EER_pct": eer_pct,
        "ASCR_pct": _ratio_pct(asc_d, asc_t),
        "IWR_pct": _ratio_pct(iw_d, iw_t),
        "RMSSE_kmh": rmsse_kmh,
        "CE_target_j": ce_t,
        "CE_driven_j": ce_d,
        "D_target_m": d_t,
        "D_driven_m": d_d,
        "IW_target_j": iw_t,
        "IW_driven_j": iw_d,
        "ASC_target_mps": asc_t,
        "ASC_driven_mps": asc_d,
    }


def gtr15_drive_quality(metrics_dict: dict[str, float],
                        rmsse_limit_kmh: float = GTR15_RMSSE_LIMITS_KMH[1]) -> dict[str, object]:
    """GTR 15 Annex 7 §7.3 drive-quality verdict from `j2951_metrics` output.

    Criteria (strict inequalities): −2.0 % < IWR < +4.0 % and RMSSE < `rmsse_limit_kmh`. GTR 15 lets the
    Contracting Party choose 0.8 or 1.3 km/h; the default is the looser 1.3 km/h. Other positive limits are
    accepted for studies. A NaN index (e.g. IWR of a cycle with no acceleration) fails. Only the single-cycle
    rule is implemented, not the multi-cycle averaging of §7.4.

    Args:
        metrics_dict: Mapping with at least `IWR_pct` and `RMSSE_kmh`.
        rmsse_limit_kmh: RMSSE limit [km/h], > 0 (default 1.3).

    Returns:
        Dict with `iwr_pass`, `rmsse_pass` and `pass` (both), plus the values tested (`IWR_pct`,
        `RMSSE_kmh`) and the limits used (`iwr_low_pct`, `iwr_high_pct`, `rmsse_limit_kmh`).

    Raises:
        TwinInputError: If a key is missing or the limit is not a finite number > 0.
    """
    limit = _finite_number("rmsse_limit_kmh", rmsse_limit_kmh, positive=True)
    missing = [k for k in ("IWR_pct", "RMSSE_kmh") if k not in metrics_dict]
    if missing:
        raise TwinInputError(f"metrics_dict lacks {', '.join(missing)} (pass the output of j2951_metrics)")
    iwr_pct = float(metrics_dict["IWR_pct"])
    rmsse_kmh = float(metrics_dict["RMSSE_kmh"])
    iwr_pass = bool(GTR15_IWR_LOW_PCT < iwr_pct < GTR15_IWR_HIGH_PCT)  # False for NaN
    rmsse_pass = bool(rmsse_kmh < limit)
    return {
        "iwr_pass": iwr_pass,
        "rmsse_pass": rmsse_pass,
        "pass": iwr_pass and rmsse_pass,
        "IWR_pct": iwr_pct,
        "RMSSE_kmh": rmsse_kmh,
        "iwr_low_pct": GTR15_IWR_LOW_PCT,
        "iwr_high_pct": GTR15_IWR_HIGH_PCT,
        "rmsse_limit_kmh": limit,
    }


# --------------------------------------------------------------------------------------------------
# speed-trace tolerance band
# --------------------------------------------------------------------------------------------------
TOLERANCE_BAND_KMH = 2.0
"""GTR 15 Annex 6 §1.2.6.6: the driven speed stays within ±2 km/h of the reference ..."""
TOLERANCE_WINDOW_S = 1.0
"""... of the reference's highest (lowest) point within ±1 s."""
TOLERANCE_MAX_EVENT_S = 1.0
"""GTR 15: an excursion outside the band may last up to 1 s ..."""
TOLERANCE_MAX_EVENTS = 10
"""... and there may be at most 10 of them per test."""
TOLERANCE_GRID_HZ = 10.0
"""Rate of the grid on which the band is checked (a numerical choice, finer than the 1 Hz trace)."""


def _sliding_extrema(x: np.ndarray, half_width: int) -> tuple[np.ndarray, np.ndarray]:
    """Max and min of x over [i − w, i + w] for every i, the window cut at the ends of the array.

    Loops over the 2w window offsets (21 points for ±1 s at 10 Hz), never over samples.
    """
    hi = x.copy()
    lo = x.copy()
    n = x.size
    for k in range(1, min(half_width, n - 1) + 1):
        np.maximum(hi[:-k], x[k:], out=hi[:-k])  # look ahead by k
        np.maximum(hi[k:], x[:-k], out=hi[k:])  # look back by k
        np.minimum(lo[:-k], x[k:], out=lo[:-k])
        np.minimum(lo[k:], x[:-k], out=lo[k:])
    return hi, lo


def tolerance_band_kmh(time_s: np.ndarray, speed_ref_kmh: np.ndarray, band_kmh: float = TOLERANCE_BAND_KMH,
                       window_s: float = TOLERANCE_WINDOW_S) -> tuple[np.ndarray, np.ndarray]:
    """GTR 15 band on a (near-uniform) time base: the reference's min (max) within +-window_s, minus (plus)
    band_kmh; the window is counted in samples of the mean step and cut at the ends of the trace.

    Returns:
        (lower, upper) edges [km/h], one per sample.
    """
    v = np.asarray(speed_ref_kmh, dtype=float)
    t = np.asarray(time_s, dtype=float)
    dt = float(t[-1] - t[0]) / (v.size - 1) if v.size > 1 else 0.0
    half = int(round(window_s / dt)) if dt > 0 else 0
    hi, lo = _sliding_extrema(v, half)
    return lo - band_kmh, hi + band_kmh


def _crossing_times(
    t_s: np.ndarray, excess: np.ndarray, starts: np.ndarray, stops: np.ndarray, step_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Times the excess crosses zero at the start and end of each run [starts[j], stops[j]] of excess > 0.

    The crossing is placed by linear interpolation between the last inside sample and the first outside
    one (and the reverse at the end). A run touching an end of the trace starts or ends there.
    """
    n = t_s.size
    start_t = t_s[starts].copy()
    has_before = starts > 0
    i = starts[has_before]
    e_in, e_out = excess[i - 1], excess[i]
    start_t[has_before] = t_s[i - 1] + step_s * (-e_in) / (e_out - e_in)
    end_t = t_s[stops].copy()
    has_after = stops < n - 1
    j = stops[has_after]
    e_out, e_in = excess[j], excess[j + 1]
    end_t[has_after] = t_s[j] + step_s * e_out / (e_out - e_in)
    return start_t, end_t


def trace_tolerance(
    time_s: object,
    speed_ref_mps: object,
    speed_mps: object,
    band_kmh: float = TOLERANCE_BAND_KMH,
    window_s: float = TOLERANCE_WINDOW_S,
    grid_hz: float = TOLERANCE_GRID_HZ,
    max_event_s: float = TOLERANCE_MAX_EVENT_S,
    max_events: int = TOLERANCE_MAX_EVENTS,
) -> dict[str, object]:
    """Check a driven trace against the GTR 15 speed tolerance band and count the excursions.

    Both traces are interpolated linearly onto a uniform grid at `grid_hz` from `time_s[0]`. The band is
    U(t) = max of the reference over [t − window, t + window] + band and L(t) = the min over the same window
    − band (the window is cut at the ends of the trace). A grid sample is outside when v > U ("high") or
    v < L ("low"); consecutive outside samples on the same side form one event. An event runs from leaving
    the band to re-entering it, each crossing placed by linear interpolation between the neighbouring grid
    samples, so its duration is resolved to better than one grid step (an event at an end of the trace
    starts or ends there). `max_deviation_kmh` is the largest distance beyond the band on the grid.

    Defaults are the WLTP rule (GTR 15 Annex 6 §1.2.6.6): ±2 km/h, ±1 s, no excursion longer than 1 s,
    at most 10. For the US rule (±2 mph, excursions < 2 s, no count limit) pass `band_kmh=3.21869`,
    `max_event_s=2.0`, `max_events` large; the US "< 2 s" is strict while `max_event_s` is an inclusive
    limit, a difference below the grid resolution.

    The window is sampled on the grid, so its effective half-width is round(window_s·grid_hz)/grid_hz; a
    reference breakpoint that falls between grid points is only seen through the interpolated values.
    Choose `grid_hz` as a multiple of the reference's sample rate (the 1 Hz cycles and 10 Hz are fine).

    Args:
        time_s: Common sample times [s], strictly increasing, any spacing.
        speed_ref_mps: Reference (schedule) speed [m/s].
        speed_mps: Driven speed [m/s].
        band_kmh: Speed tolerance added to the window max / taken from the window min [km/h], >= 0.
        window_s: Half-width of the time window [s], >= 0.
        grid_hz: Evaluation grid rate [Hz], > 0.
        max_event_s: Longest allowed single excursion [s] (inclusive), >= 0.
        max_events: Largest allowed number of excursions, >= 0.

    Returns:
        Dict with `time_outside_tolerance_s` (sum of event durations), `events` (list of dicts with
        `start_s`, `end_s`, `duration_s`, `side` 'high'/'low', `max_deviation_kmh`), `n_events`,
        `longest_event_s` (0.0 without events), `valid` (no event longer than `max_event_s` and
        `n_events` ≤ `max_events`), `rmse_kmh` and `max_error_kmh` (largest |driven − reference|), both of
        the plain speed error on the grid.

    Raises:
        TwinInputError: For bad traces or a non-finite / out-of-range setting.
    """
    band = _finite_number("band_kmh", band_kmh, non_negative=True)
    window = _finite_number("window_s", window_s, non_negative=True)
    rate_hz = _finite_number("grid_hz", grid_hz, positive=True)
    max_event = _finite_number("max_event_s", max_event_s, non_negative=True)
    if isinstance(max_events, bool) or not isinstance(max_events, (int, np.integer)) or max_events < 0:
        raise TwinInputError(f"max_events must be an integer >= 0, got {max_events!r}")
    t = _as_time(time_s)
    v_ref_raw = _as_trace("speed_ref_mps", speed_ref_mps, t.size)
    v_raw = _as_trace("speed_mps", speed_mps, t.size)

    step_s = 1.0 / rate_hz
    grid_s = _uniform_grid(float(t[0]), float(t[-1]), step_s)
    v_ref_kmh = np.interp(grid_s, t, v_ref_raw) * MPS_TO_KPH
    v_kmh = np.interp(grid_s, t, v_raw) * MPS_TO_KPH

    ref_max_kmh, ref_min_kmh = _sliding_extrema(v_ref_kmh, int(round(window * rate_hz)))
    excess_high_kmh = v_kmh - (ref_max_kmh + band)
    excess_low_kmh = (ref_min_kmh - band) - v_kmh
    # side: +1 above the band, -1 below, 0 inside (both cannot hold: U - L >= 2·band >= 0, ties are inside)
    side = (excess_high_kmh > 0.0).astype(np.int8) - (excess_low_kmh > 0.0).astype(np.int8)

    change = np.flatnonzero(np.diff(side)) + 1
    run_starts = np.concatenate(([0], change))
    run_stops = np.concatenate((change - 1, [side.size - 1]))
    run_side = side[run_starts]
    keep = run_side != 0
    starts, stops, ev_side = run_starts[keep], run_stops[keep], run_side[keep]

    events: list[dict[str, object]] = []
    durations_s = np.zeros(0)
    if starts.size:
        # per event, use the excess of the event's own side for the crossings and the peak
        high = ev_side > 0
        start_t = np.empty(starts.size)
        end_t = np.empty(starts.size)
        peak_kmh = np.empty(starts.size)
        for mask, ex in ((high, excess_high_kmh), (~high, excess_low_kmh)):
            if np.any(mask):
                st, sp = starts[mask], stops[mask]
                start_t[mask], end_t[mask] = _crossing_times(grid_s, ex, st, sp, step_s)
                # segment maxima with one reduceat; a sentinel keeps the closing index in range
                bounds = np.empty(2 * st.size, dtype=np.intp)
                bounds[0::2], bounds[1::2] = st, sp + 1
                peak_kmh[mask] = np.maximum.reduceat(np.append(ex, -np.inf), bounds)[0::2]
        durations_s = end_t - start_t
        events = [
            {
                "start_s": float(start_t[k]),
                "end_s": float(end_t[k]),
                "duration_s": float(durations_s[k]),
                "side": "high" if high[k] else "low",
                "max_deviation_kmh": float(peak_kmh[k]),
            }
            for k in range(starts.size)  # one iteration per event, not per sample
        ]

    n_events = len(events)
    longest_s = float(durations_s.max()) if n_events else 0.0
    error_kmh = v_kmh - v_ref_kmh
    return {
        "time_outside_tolerance_s": float(durations_s.sum()),
        "events": events,
        "n_events": n_events,
        "longest_event_s": longest_s,
        "valid": bool(longest_s <= max_event and n_events <= max_events),
        "rmse_kmh": float(np.sqrt(np.mean(error_kmh**2))),
        "max_error_kmh": float(np.max(np.abs(error_kmh))),
    }
