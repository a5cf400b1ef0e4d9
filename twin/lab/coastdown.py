"""Road-load coefficients from coast-down runs, by the speed-band method of UN GTR 15 Annex 4 (§4.3) and
SAE J2263: F_j = m_eq (2 dv) / dt_j for each reference speed v_j, where dt_j is the time to coast from
v_j + dv to v_j - dv (harmonic mean over the runs), then F = f0 + f1 v + f2 v^2 fitted to the F_j.

m_eq is the coasting van's equivalent mass in neutral: the test mass plus the inertia of what still turns
with the wheels (wheels; gearbox output shaft and differential carrier through the final drive; the
motor side is disconnected) — eq. 5 without its motor-side term, plus the two shafts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.errors import TwinInputError
from twin.units import KPH_TO_MPS, MPS_TO_KPH

REFERENCE_SPEEDS_KPH: tuple[float, ...] = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)
"""GTR 15 Annex 4 reference speeds, km/h (those inside the coast are used)."""
BAND_HALF_WIDTH_KPH = 5.0
"""dv: each band is v_j +/- 5 km/h (the recommended width)."""
TOLERANCE_N = 10.0
"""GTR 15 Annex 4 §8.1: a road load is matched when it is within 10 N at every reference speed."""
_H = {3: 4.3, 4: 3.2, 5: 2.8, 6: 2.6, 7: 2.5, 8: 2.4, 9: 2.3}  # statistical-accuracy factor h(n), 2.2 from 10 on
MAX_RISE_KPH = 1.0
"""After its top speed a coast may rise by at most this much (sensor noise); more and it is not a coast."""


def _crossing_s(t: np.ndarray, v_kph: np.ndarray, level_kph: float, window_s: float = 0.5) -> float:
    """When the coast first reaches `level_kph`: a straight line through the samples within +/- window_s
    of the first sample at or below the level (so one noisy sample does not decide it)."""
    i = int(np.flatnonzero(v_kph <= level_kph)[0])
    sel = np.abs(t - t[i]) <= window_s + 1e-9
    if sel.sum() >= 3:
        b, a = np.polyfit(t[sel] - t[i], v_kph[sel], 1)
        if b < 0:
            return float(t[i] + (level_kph - a) / b)
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (v_kph[i - 1] - level_kph) / (v_kph[i - 1] - v_kph[i]) * (t[i] - t[i - 1]))


def band_times_s(time_s: np.ndarray, speed_mps: np.ndarray, where: str,
                 ref_kph: tuple[float, ...] = REFERENCE_SPEEDS_KPH, dv_kph: float = BAND_HALF_WIDTH_KPH
                 ) -> dict[float, float]:
    """Coast time through each band v_j +/- dv that the run covers, s (from its top speed on)."""
    v = np.asarray(speed_mps, dtype=float) * MPS_TO_KPH
    t = np.asarray(time_s, dtype=float)
    k = int(np.argmax(v))
    t, v = t[k:], v[k:]
    running_min = np.minimum.accumulate(v)
    if float(np.max(v - running_min)) > MAX_RISE_KPH:
        j = int(np.argmax(v - running_min))
        raise TwinInputError(f"{where}: speed rises by {v[j] - running_min[j]:.2f} km/h at t = {t[j]:g} s during the "
                             f"coast (at most {MAX_RISE_KPH:g} km/h); is the gearbox in neutral, the pedal off?")
    out = {}
    for vj in ref_kph:
        hi, lo = vj + dv_kph, vj - dv_kph
        if v[0] < hi + 0.5 or v[-1] > lo - 0.5:
            continue
        out[vj] = _crossing_s(t, v, lo) - _crossing_s(t, v, hi)
    return out


def fit_coastdown(runs: list[tuple[np.ndarray, np.ndarray, str]], m_eq_kg: float,
                  dv_kph: float = BAND_HALF_WIDTH_KPH, ref_kph: tuple[float, ...] = REFERENCE_SPEEDS_KPH
                  ) -> dict[str, Any]:
    """F0, F1, F2 with standard errors, 95 % intervals and correlations from one or more coast-downs.

    Args:
        runs: (time_s, speed_mps, name) per coast-down run.
        m_eq_kg: equivalent mass of the coasting van (test mass + rotating inertia in neutral).
        dv_kph: half width of the speed bands.
        ref_kph: reference speeds.

    Raises:
        TwinInputError: a run that is not a coast, or fewer than 4 bands common to all runs.
    """
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    per_run = [band_times_s(t, v, name, ref_kph, dv_kph) for t, v, name in runs]
    common = sorted(set.intersection(*(set(b) for b in per_run)))
    if len(common) < 4:
        raise TwinInputError(f"coast-down: {len(common)} speed band(s) of +/-{dv_kph:g} km/h covered by every run "
                             f"({', '.join(f'{x:g}' for x in common) or 'none'} km/h); 4 are needed for three "
                             f"coefficients with a confidence (coast from at least {common[0] + 40 if common else 65:g} "
                             f"km/h down to 15 km/h)")
    n_runs = len(runs)
    vj = np.array(common) * KPH_TO_MPS
    dts = np.array([[b[x] for x in common] for b in per_run])  # runs x bands
    if np.any(dts <= 0):
        raise TwinInputError("coast-down: a speed band with a non-positive coast time")
    dt_h = n_runs / np.sum(1.0 / dts, axis=0)  # harmonic mean over the runs (GTR 15 Annex 4 §4.3.1.4)
    f_j = m_eq_kg * (2.0 * dv_kph * KPH_TO_MPS) / dt_h

    def resid(x: np.ndarray) -> np.ndarray:
        return x[0] + x[1] * vj + x[2] * vj ** 2 - f_j

    def jac(x: np.ndarray) -> np.ndarray:  # noqa: ARG001 - linear in the coefficients
        return np.column_stack([np.ones_like(vj), vj, vj ** 2])

    x0 = np.polyfit(vj, f_j, 2)[::-1]
    sol = least_squares(resid, x0, jac=jac, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    dof = vj.size - 3
    r = sol.fun
    s2 = float(r @ r) / dof
    jm = sol.jac
    cov = s2 * np.linalg.inv(jm.T @ jm)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se) if np.all(se > 0) else np.full((3, 3), np.nan)
    q = float(student_t.ppf(0.975, dof))
    keys = ("f0_n", "f1_n_per_mps", "f2_n_per_mps2")
    bands = []
    for i, v in enumerate(common):
        row = {"speed_kmh": v, "coast_time_s": float(dt_h[i]), "force_n": float(f_j[i]),
               "fitted_force_n": float(f_j[i] + r[i]), "residual_n": float(r[i])}
        if n_runs >= 3:
            sd = float(np.std(dts[:, i], ddof=1))
            h = _H.get(n_runs, 2.2)
            row["statistical_accuracy_pct"] = 100.0 * h * sd / (math.sqrt(n_runs) * float(dt_h[i]))
        bands.append(row)
    return {
        "coefficients": {k: float(x) for k, x in zip(keys, sol.x)},
        "standard_error": {k: float(x) for k, x in zip(keys, se)},
        "ci95": {k: [float(x - q * e), float(x + q * e)] for k, x, e in zip(keys, sol.x, se)},
        "correlation": {a: {b: float(corr[i, j]) for j, b in enumerate(keys)} for i, a in enumerate(keys)},
        "rms_residual_n": math.sqrt(float(r @ r) / vj.size),
        "m_eq_kg": float(m_eq_kg), "band_half_width_kmh": float(dv_kph), "n_runs": n_runs, "bands": bands,
        "method": "GTR 15 Annex 4 §4.3 speed bands, three-term least squares (scipy.optimize.least_squares)",
    }


def params_yaml_text(fit: dict[str, Any], sources: list[str]) -> str:
    """The fitted coefficients as a road_load block of the parameter file, with their provenance."""
    c, se = fit["coefficients"], fit["standard_error"]
    lines = [f"# road load fitted by `twin coastdown` to {', '.join(sources)}",
             f"# {fit['method']}; m_eq {fit['m_eq_kg']:.1f} kg; bands of +/-{fit['band_half_width_kmh']:g} km/h",
             "road_load:"]
    for k in ("f0_n", "f1_n_per_mps", "f2_n_per_mps2"):
        lines.append(f"  {k}: {c[k]:.6g}    # +/- {se[k]:.3g} (1 standard error)")
    return "\n".join(lines) + "\n"
