"""Tests of twin.lab.metrics against hand calculations (J2951 indices, GTR 15 verdict, tolerance band)."""

from __future__ import annotations

import ast
import math
import time
from pathlib import Path

import numpy as np
import pytest

import twin.lab.metrics as metrics_module
from twin.errors import TwinInputError
from twin.lab.metrics import gtr15_drive_quality, j2951_metrics, trace_tolerance

KMH = 1.0 / 3.6  # m/s per km/h
ROAD_LOAD = {"f0_n": 150.0, "f1_n_per_mps": 1.5, "f2_n_per_mps2": 0.45}
MASS_KG = 1370.0


def _trapezoid_cycle(step_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """5 s rest, 15 s ramp to 15 m/s (1 m/s²), 60 s cruise, 15 s ramp down, 5 s rest (100 s)."""
    t_s = np.arange(0.0, 100.0 + step_s / 2, step_s)
    v_mps = np.interp(t_s, [0.0, 5.0, 20.0, 80.0, 95.0, 100.0], [0.0, 0.0, 15.0, 15.0, 0.0, 0.0])
    return t_s, v_mps


def _smooth_by_hand(v: np.ndarray) -> np.ndarray:
    """Two passes of a 5-point centred mean with the end values repeated, written as an explicit loop."""
    out = v.copy()
    for _ in range(2):
        prev = out.copy()
        n = prev.size
        for i in range(n):
            out[i] = sum(prev[min(max(j, 0), n - 1)] for j in range(i - 2, i + 3)) / 5.0
    return out


# --------------------------------------------------------------------------------------------------
# module hygiene
# --------------------------------------------------------------------------------------------------
def test_metrics_module_imports_neither_mujoco_nor_pandas() -> None:
    tree = ast.parse(Path(metrics_module.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    assert not imported & {"mujoco", "pandas"}


# --------------------------------------------------------------------------------------------------
# SAE J2951
# --------------------------------------------------------------------------------------------------
def test_identical_traces_give_zero_ratings() -> None:
    t_s, v_mps = _trapezoid_cycle()
    m = j2951_metrics(t_s, v_mps, v_mps.copy(), mass_kg=MASS_KG, **ROAD_LOAD)
    for key in ("ER_pct", "DR_pct", "EER_pct", "ASCR_pct", "IWR_pct", "RMSSE_kmh"):
        assert m[key] == 0.0, key
    assert m["CE_target_j"] > 0.0 and m["IW_target_j"] > 0.0 and m["ASC_target_mps"] > 0.0


def test_speed_scaled_by_1_01_gives_dr_of_one_percent_and_rmsse_of_one_percent_rms() -> None:
    # Non-uniform sample times over 300 s (5 periods); the speed never comes near the 0.03 m/s clamp, and
    # interpolation and smoothing are linear, so the driven 10 Hz trace is exactly 1.01 x the target one.
    rng = np.random.default_rng(0)
    t_s = np.concatenate(([0.0], np.sort(rng.uniform(0.0, 300.0, 4000)), [300.0]))
    v_t = 10.0 + 5.0 * np.sin(2.0 * np.pi * t_s / 60.0)
    m = j2951_metrics(t_s, v_t, 1.01 * v_t, mass_kg=MASS_KG, **ROAD_LOAD)
    np.testing.assert_allclose(m["DR_pct"], 1.0, rtol=1e-9)  # D_D/D_T = 1.01 exactly
    np.testing.assert_allclose(m["D_driven_m"] / m["D_target_m"], 1.01, rtol=1e-12)

    # RMSSE by hand: 0.01 x RMS of the hand-smoothed 10 Hz target, in km/h (same arithmetic, to 1e-9).
    grid_s = np.arange(3001) * 0.1
    v10 = _smooth_by_hand(np.interp(grid_s, t_s, v_t))
    rmsse_hand_kmh = 0.01 * math.sqrt(float(np.mean(v10**2))) * 3.6
    np.testing.assert_allclose(m["RMSSE_kmh"], rmsse_hand_kmh, rtol=1e-9)
    # ... and analytically: RMS of 10 + 5 sin over whole periods is sqrt(10² + 5²/2). The resampling of the
    # random samples and the smoothing (gain 0.999 at a 60 s period) change it by < 0.1 %.
    np.testing.assert_allclose(m["RMSSE_kmh"], 0.036 * math.sqrt(100.0 + 12.5), rtol=1e-3)


def test_constant_cruise_cycle_energy_is_road_load_force_times_distance() -> None:
    v_mps, duration_s = 20.0, 100.0
    t_s = np.linspace(0.0, duration_s, 201)  # 2 Hz input, resampled to 10 Hz
    v = np.full_like(t_s, v_mps)
    m = j2951_metrics(t_s, v, v, mass_kg=MASS_KG, **ROAD_LOAD)
    force_n = 150.0 + 1.5 * 20.0 + 0.45 * 20.0**2  # = 360 N
    distance_m = v_mps * duration_s  # = 2000 m
    np.testing.assert_allclose(m["D_target_m"], distance_m, rtol=1e-12)
    np.testing.assert_allclose(m["CE_target_j"], force_n * distance_m, rtol=1e-12)  # 720 kJ
    assert m["IW_target_j"] == 0.0 and m["ASC_target_mps"] == 0.0
    assert math.isnan(m["IWR_pct"]) and math.isnan(m["ASCR_pct"])  # 0/0: no acceleration to rate
    # The EPA end handling ("zero") pulls the ends of a cruise to rest, which adds spurious energy.
    m_zero = j2951_metrics(t_s, v, v, mass_kg=MASS_KG, ends="zero", **ROAD_LOAD)
    assert m_zero["IW_target_j"] > 0.0


def test_energy_ratings_on_a_scaled_cruise_match_hand_values() -> None:
    t_s = np.linspace(0.0, 100.0, 101)
    v = np.full_like(t_s, 20.0)
    # Pure f2 load: CE ∝ V³·T, so ER = 1.01³ − 1, DR = 1 %, EER = 1 − 1.01/1.01³.
    m = j2951_metrics(t_s, v, 1.01 * v, 0.0, 0.0, 0.45, MASS_KG)
    np.testing.assert_allclose(m["ER_pct"], (1.01**3 - 1.0) * 100.0, rtol=1e-10)
    np.testing.assert_allclose(m["EER_pct"], (1.0 - 1.01 / 1.01**3) * 100.0, rtol=1e-10)
    # Pure f0 load: energy per distance is unchanged, so ER = DR and EER = 0.
    m0 = j2951_metrics(t_s, v, 1.01 * v, 150.0, 0.0, 0.0, MASS_KG)
    np.testing.assert_allclose(m0["ER_pct"], 1.0, rtol=1e-10)
    assert abs(m0["EER_pct"]) < 1e-10


def _wiggled(t_s: np.ndarray, v_mps: np.ndarray, amp_mps: float, period_s: float, n: int) -> np.ndarray:
    """Add n whole sine periods of amplitude amp_mps to the cruise, starting at t = 30 s."""
    t_rel = t_s - 30.0
    on = (t_rel >= 0.0) & (t_rel <= n * period_s)
    return v_mps + np.where(on, amp_mps * np.sin(2.0 * np.pi * t_rel / period_s), 0.0)


def test_iwr_is_positive_for_a_driven_trace_with_extra_accelerations() -> None:
    t_s, v_t = _trapezoid_cycle()
    amp_mps, period_s, n = 0.3, 5.0, 8  # wiggle on 30 s to 70 s, clear of the ramps
    v_d = _wiggled(t_s, v_t, amp_mps, period_s, n)
    m = j2951_metrics(t_s, v_t, v_d, mass_kg=MASS_KG, **ROAD_LOAD)
    assert m["IWR_pct"] > 0.0 and m["ASCR_pct"] > 0.0

    # Hand calculation. The ramps are the same in both traces and the target has a = 0 in the cruise, so
    # IW_D − IW_T is the wiggle's own positive inertial work: M_e·Σ ∫ v dv over its rising parts
    # = M_e·V·2A·n (the v² terms cancel over whole periods). ASC grows by the wiggle's total variation 4A·n.
    # A is the amplitude after two 5-point means, gain H² with H = (1 + 2cos ω + 2cos 2ω)/5, ω = 2π·0.1/5,
    # times cos(ω/2): the peaks (at 1.25 s + k·2.5 s) fall halfway between 10 Hz samples.
    omega = 2.0 * np.pi * 0.1 / period_s
    gain_smoothing = ((1.0 + 2.0 * math.cos(omega) + 2.0 * math.cos(2.0 * omega)) / 5.0) ** 2
    amp_smoothed_mps = amp_mps * gain_smoothing * math.cos(omega / 2.0)
    m_e_kg = 1.015 * MASS_KG
    # The discrete sums telescope between sampled extrema, so this is exact to rounding; 0.05 % is margin.
    np.testing.assert_allclose(
        m["IW_driven_j"] - m["IW_target_j"], m_e_kg * 15.0 * 2.0 * amp_smoothed_mps * n, rtol=5e-4
    )
    np.testing.assert_allclose(
        m["ASC_driven_mps"] - m["ASC_target_mps"], 4.0 * amp_smoothed_mps * n, rtol=5e-4
    )
    # The target's IW is the kinetic energy of the ramp up, M_e·V²/2 (the sum telescopes on a smoothed ramp).
    np.testing.assert_allclose(m["IW_target_j"], m_e_kg * 15.0**2 / 2.0, rtol=1e-6)

    # The mass cancels in IWR; swapping the roles gives a negative IWR (the driver smoothed the trace).
    m_heavy = j2951_metrics(t_s, v_t, v_d, mass_kg=3.0 * MASS_KG, **ROAD_LOAD)
    np.testing.assert_allclose(m_heavy["IWR_pct"], m["IWR_pct"], rtol=1e-12)
    m_smoothed = j2951_metrics(t_s, v_d, v_t, mass_kg=MASS_KG, **ROAD_LOAD)
    assert m_smoothed["IWR_pct"] < 0.0


def test_epa_end_handling_matches_edge_handling_for_a_cycle_starting_and_ending_at_rest() -> None:
    t_s, v_t = _trapezoid_cycle()
    v_d = _wiggled(t_s, v_t, 0.3, 5.0, 8)
    m_edge = j2951_metrics(t_s, v_t, v_d, mass_kg=MASS_KG, **ROAD_LOAD)
    m_zero = j2951_metrics(t_s, v_t, v_d, mass_kg=MASS_KG, ends="zero", **ROAD_LOAD)
    for key, value in m_edge.items():
        np.testing.assert_allclose(m_zero[key], value, rtol=1e-12, atol=1e-12, err_msg=key)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"time_s": [0.0, 1.0, 1.0, 2.0]}, "strictly increasing"),
        ({"speed_driven_mps": [0.0, 1.0, 2.0]}, "same length"),
        ({"speed_target_mps": [0.0, math.nan, 2.0, 3.0]}, "finite"),
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"f2_n_per_mps2": math.inf}, "f2_n_per_mps2"),
        ({"ends": "reflect"}, "ends"),
    ],
)
def test_j2951_bad_input_raises(kwargs: dict, match: str) -> None:
    args = {
        "time_s": [0.0, 1.0, 2.0, 3.0],
        "speed_target_mps": [0.0, 1.0, 2.0, 3.0],
        "speed_driven_mps": [0.0, 1.0, 2.0, 3.0],
        "mass_kg": MASS_KG,
        **ROAD_LOAD,
    }
    args.update(kwargs)
    with pytest.raises(TwinInputError, match=match):
        j2951_metrics(**args)


# --------------------------------------------------------------------------------------------------
# GTR 15 verdict
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("iwr_pct", "expected"),
    [(-2.0, False), (-1.999, True), (0.0, True), (3.999, True), (4.0, False), (math.nan, False)],
)
def test_gtr15_iwr_band_is_strict(iwr_pct: float, expected: bool) -> None:
    verdict = gtr15_drive_quality({"IWR_pct": iwr_pct, "RMSSE_kmh": 0.1})
    assert verdict["iwr_pass"] is expected
    assert verdict["rmsse_pass"] is True
    assert verdict["pass"] is expected


@pytest.mark.parametrize(
    ("rmsse_kmh", "limit_kmh", "expected"),
    [(1.299, 1.3, True), (1.3, 1.3, False), (0.799, 0.8, True), (0.8, 0.8, False), (1.0, 0.8, False)],
)
def test_gtr15_rmsse_limit_is_strict(rmsse_kmh: float, limit_kmh: float, expected: bool) -> None:
    verdict = gtr15_drive_quality({"IWR_pct": 1.0, "RMSSE_kmh": rmsse_kmh}, rmsse_limit_kmh=limit_kmh)
    assert verdict["rmsse_pass"] is expected
    assert verdict["pass"] is expected


def test_gtr15_default_rmsse_limit_is_1_3_kmh_and_bad_input_raises() -> None:
    assert gtr15_drive_quality({"IWR_pct": 0.0, "RMSSE_kmh": 1.0})["pass"] is True
    assert gtr15_drive_quality({"IWR_pct": 0.0, "RMSSE_kmh": 1.0})["rmsse_limit_kmh"] == 1.3
    with pytest.raises(TwinInputError, match="RMSSE_kmh"):
        gtr15_drive_quality({"IWR_pct": 0.0})
    with pytest.raises(TwinInputError, match="rmsse_limit_kmh"):
        gtr15_drive_quality({"IWR_pct": 0.0, "RMSSE_kmh": 1.0}, rmsse_limit_kmh=-1.0)


# --------------------------------------------------------------------------------------------------
# speed-trace tolerance band
# --------------------------------------------------------------------------------------------------
def _gentle_ramp() -> tuple[np.ndarray, np.ndarray]:
    """10 Hz, 200 s, 5 m/s + 0.1 m/s² · t. The low band is ref − 0.36 − 2 km/h (window min is ref(t − 1))."""
    t_s = np.arange(2001) * 0.1
    return t_s, 5.0 + 0.1 * t_s


def _with_dips(t_s: np.ndarray, v_mps: np.ndarray, starts_s: list[float], length_s: float) -> np.ndarray:
    out = v_mps.copy()
    for s in starts_s:
        out[(t_s >= s - 1e-9) & (t_s < s + length_s - 1e-9)] -= 3.0 * KMH
    return out


def test_two_second_dip_is_one_low_event_of_about_two_seconds() -> None:
    t_s, v_ref = _gentle_ramp()
    r = trace_tolerance(t_s, v_ref, _with_dips(t_s, v_ref, [100.0], 2.0))
    assert r["n_events"] == 1
    ev = r["events"][0]
    assert ev["side"] == "low"
    # The dip is a step on 10 Hz samples, so its edges are known to one grid step: tolerance 0.1 s.
    assert abs(ev["duration_s"] - 2.0) <= 0.1
    assert abs(ev["start_s"] - 100.0) <= 0.1
    np.testing.assert_allclose(ev["max_deviation_kmh"], 3.0 - 2.0 - 0.36, atol=1e-9)
    np.testing.assert_allclose(r["time_outside_tolerance_s"], ev["duration_s"])
    assert r["longest_event_s"] == ev["duration_s"]
    assert r["valid"] is False  # longer than 1 s
    np.testing.assert_allclose(r["max_error_kmh"], 3.0, atol=1e-9)


def test_half_second_dip_counts_but_keeps_the_test_valid() -> None:
    t_s, v_ref = _gentle_ramp()
    r = trace_tolerance(t_s, v_ref, _with_dips(t_s, v_ref, [100.0], 0.5))
    assert r["n_events"] == 1
    assert abs(r["events"][0]["duration_s"] - 0.5) <= 0.1  # one grid step, as above
    assert r["valid"] is True


def test_more_than_ten_short_events_invalidate_the_test() -> None:
    t_s, v_ref = _gentle_ramp()
    v_ten = _with_dips(t_s, v_ref, [10.0 * k + 10.0 for k in range(10)], 0.5)
    v_eleven = _with_dips(t_s, v_ref, [10.0 * k + 10.0 for k in range(11)], 0.5)
    ten = trace_tolerance(t_s, v_ref, v_ten)
    eleven = trace_tolerance(t_s, v_ref, v_eleven)
    assert (ten["n_events"], ten["valid"]) == (10, True)
    assert (eleven["n_events"], eleven["valid"]) == (11, False)
    assert trace_tolerance(t_s, v_ref, v_eleven, max_events=11)["valid"] is True


def test_a_bump_above_the_band_is_a_high_event() -> None:
    t_s, v_ref = _gentle_ramp()
    v = v_ref.copy()
    v[(t_s >= 50.0) & (t_s < 50.5)] += 3.0 * KMH
    r = trace_tolerance(t_s, v_ref, v)
    assert [e["side"] for e in r["events"]] == ["high"]
    # upper band: window max ref(t + 1) + 2 km/h = ref + 2.36 km/h
    np.testing.assert_allclose(r["events"][0]["max_deviation_kmh"], 3.0 - 2.36, atol=1e-9)


def _steep_ramp() -> tuple[np.ndarray, np.ndarray]:
    """1 Hz, 40 s: rest to 10 s, 1 m/s² to 10 m/s at 20 s, then cruise."""
    t_s = np.arange(41, dtype=float)
    return t_s, np.clip(t_s - 10.0, 0.0, 10.0)


@pytest.mark.parametrize("lag_s", [0.8, 1.5])
def test_lag_within_the_one_second_window_stays_inside_the_band(lag_s: float) -> None:
    # On a 3.6 km/h/s ramp the low band is ref − 3.6 − 2 km/h: a lag up to 1 + 2/3.6 = 1.556 s is tolerated.
    t_s, v_ref = _steep_ramp()
    fine_s = np.arange(4001) * 0.01
    ref_fine = np.interp(fine_s, t_s, v_ref)
    v_lag = np.interp(fine_s - lag_s, t_s, v_ref)
    r = trace_tolerance(fine_s, ref_fine, v_lag)
    assert r["n_events"] == 0 and r["valid"] is True and r["time_outside_tolerance_s"] == 0.0
    np.testing.assert_allclose(r["max_error_kmh"], 3.6 * lag_s, atol=1e-9)
    if lag_s == 0.8:
        # ∫e² dt = 2·∫_0^0.8 (3.6 s)² ds + 2.88²·9.2 over the 40 s trace; grid mean vs integral: 1 %
        mean_sq = (2.0 * 3.6**2 * 0.8**3 / 3.0 + 2.88**2 * 9.2) / 40.0
        np.testing.assert_allclose(r["rmse_kmh"], math.sqrt(mean_sq), rtol=1e-2)


def test_lag_of_two_seconds_leaves_the_band() -> None:
    t_s, v_ref = _steep_ramp()
    fine_s = np.arange(4001) * 0.01
    r = trace_tolerance(fine_s, np.interp(fine_s, t_s, v_ref), np.interp(fine_s - 2.0, t_s, v_ref))
    # Hand: driven ref(t − 2) < ref(t − 1) − 2/3.6 from t = 11 + 2/3.6 to t = 22 − 2/3.6; peak 7.2 − 5.6.
    assert r["n_events"] == 1 and r["events"][0]["side"] == "low"
    ev = r["events"][0]
    np.testing.assert_allclose(ev["start_s"], 11.0 + 2.0 / 3.6, atol=1e-6)  # piecewise linear: exact
    np.testing.assert_allclose(ev["end_s"], 22.0 - 2.0 / 3.6, atol=1e-6)
    np.testing.assert_allclose(ev["max_deviation_kmh"], 1.6, atol=1e-9)
    assert r["valid"] is False


def test_trace_tolerance_is_fast_on_a_half_hour_trace() -> None:
    t_s = np.arange(18001) * 0.1  # 1800 s at 10 Hz
    v_ref = 12.0 + 8.0 * np.sin(t_s / 40.0)
    v = v_ref + 0.4 * np.sin(t_s / 3.0)
    best_s = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        trace_tolerance(t_s, v_ref, v)
        best_s = min(best_s, time.perf_counter() - t0)
    assert best_s < 0.05  # a few ms in practice; 50 ms leaves room for a loaded CI machine


def test_trace_tolerance_bad_settings_raise() -> None:
    t_s, v_ref = _gentle_ramp()
    with pytest.raises(TwinInputError, match="grid_hz"):
        trace_tolerance(t_s, v_ref, v_ref, grid_hz=0.0)
    with pytest.raises(TwinInputError, match="max_events"):
        trace_tolerance(t_s, v_ref, v_ref, max_events=-1)
    with pytest.raises(TwinInputError, match="speed_mps"):
        trace_tolerance(t_s, v_ref, v_ref[:-1])


def test_tolerance_band_against_a_plain_loop():
    """Band edges = min/max of the reference within +-1 s (cut at the ends) -/+ 2 km/h, checked sample by sample."""
    from twin.lab.metrics import tolerance_band_kmh

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 60.0, 0.05)
    v = np.cumsum(rng.normal(0.0, 0.5, t.size)).clip(0.0)
    lo, hi = tolerance_band_kmh(t, v)
    for i in range(0, t.size, 37):
        w = v[max(0, i - 20): i + 21]
        assert lo[i] == w.min() - 2.0 and hi[i] == w.max() + 2.0
