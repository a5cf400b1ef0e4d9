"""Tests of twin.lab.wltc against the numbers of UN GTR No. 15 Annex 1 (class limits §2/§3.3, downscaling
§8, capped speed §9) and against calculations written out here by hand, not against the module's own
output."""

from __future__ import annotations

import numpy as np
import pytest

from twin.lab import wltc
from twin.config import load_vehicle
from twin.cycles import load_cycle
from twin.errors import TwinInputError

# ------------------------------------------------------------------------------------------ classes


@pytest.mark.parametrize(("pmr", "cls"), [(5.0, 1), (22.0, 1), (22.001, 2), (34.0, 2), (34.001, 3), (120.0, 3)])
def test_class_boundaries_by_pmr(pmr: float, cls: int) -> None:
    """§2.1-2.3: class 1 up to and including 22 W/kg, class 2 up to and including 34 W/kg."""
    assert wltc.class_by_pmr(pmr) == cls


@pytest.mark.parametrize(("v_max", "sub"), [(90.0, "3a"), (119.9, "3a"), (120.0, "3b"), (180.0, "3b")])
def test_class3_subclass_by_vmax(v_max: float, sub: str) -> None:
    """§3.3.1 / §3.3.2: 3a below 120 km/h, 3b from 120 km/h."""
    assert wltc.class3_subclass(v_max) == sub


def test_van_pmr_and_class_hand_computed() -> None:
    """The van: 25.92 kW / (1370 kg - 75 kg) = 20.02 W/kg -> class 1 by PMR; as an Annex 8 (electric)
    vehicle it is class 3, and with v_max below 120 km/h class 3a."""
    p = load_vehicle()
    assert wltc.pmr_w_per_kg(p) == pytest.approx(25920.0 / 1295.0, rel=1e-12)
    assert wltc.class_by_pmr(wltc.pmr_w_per_kg(p)) == 1
    assert wltc.v_max_kph(p) < 120.0
    assert wltc.assigned_class(p) == "3a"
    assert wltc.assigned_class(p, annex8=False) == "1"


# ------------------------------------------------------------------------------ downscaling constants


@pytest.mark.parametrize(("cls", "r0", "a1", "b1"), [(1, 0.978, 0.680, -0.665), (2, 0.866, 0.606, -0.525),
                                                     (3, 0.867, 0.588, -0.510)])
def test_downscaling_constants(cls: int, r0: float, a1: float, b1: float) -> None:
    """§8.3 constants r0, a1, b1 per class."""
    spec = wltc.DOWNSCALE[cls]
    assert (spec.r0, spec.a1, spec.b1) == (r0, a1, b1)
    # below r0 no downscaling; at and above it the straight line
    assert wltc.downscale_factor_from_ratio(r0 - 1e-6, spec) == 0.0
    assert wltc.downscale_factor_from_ratio(1.5, spec) == pytest.approx(a1 * 1.5 + b1, abs=1e-15)


@pytest.mark.parametrize(("name", "cls", "t", "v", "a", "phase"), [
    ("wltc1", 1, 764, 61.4, 0.22, "Medium"),
    ("wltc2", 2, 1574, 109.9, 0.36, "Extra-High"),
    ("wltc3a", 3, 1566, 111.9, 0.50, "Extra-High"),
    ("wltc3b", 3, 1566, 111.9, 0.50, "Extra-High"),
])
def test_reference_points_are_on_the_trace(name: str, cls: int, t: int, v: float, a: float, phase: str) -> None:
    """§8.3 reference points: the trace has that speed at that second, and the forward difference
    (v(t+1) - v(t)) / 3.6 is the acceleration of the table to its two decimals."""
    spec = wltc.DOWNSCALE[cls]
    assert (spec.ref_time_s, spec.ref_speed_kph, spec.ref_accel_mps2) == (t, v, a)
    c = load_cycle(name)
    vk = c.speed_kph
    assert vk[t] == pytest.approx(v, abs=1e-9)
    assert round((vk[t + 1] - vk[t]) / 3.6, 2) == a
    # the downscaled section lies inside one phase of the cycle
    assert {c.phase[i] for i in range(spec.t_start_s, spec.t_end_s + 1)} == {phase}


@pytest.mark.parametrize(("name", "cls", "v_end"), [("wltc1", 1, 36.7), ("wltc2", 2, 90.4), ("wltc3b", 3, 82.6)])
def test_deceleration_anchor_speeds(name: str, cls: int, v_end: float) -> None:
    """§8.2: f_corr_dec = (v_dsc(tip) - V) / (v(tip) - V) with V = 36.7, 90.4, 82.6 km/h: the speed of
    the trace at the first second after the deceleration section. In classes 2 and 3 the section's tip
    is the cycle's peak (123.1, 131.3 km/h); class 1's section 651-906 s spans a whole hill of Medium1."""
    spec = wltc.DOWNSCALE[cls]
    vk = load_cycle(name).speed_kph
    assert vk[spec.t_end_s] == pytest.approx(v_end, abs=1e-9)
    if cls > 1:
        assert vk[spec.t_tip_s] == pytest.approx(vk.max(), abs=1e-9)


# -------------------------------------------------------------------------------------- f_dsc


def test_f_dsc_hand_computed_for_a_stated_vehicle() -> None:
    """A class 3 vehicle: P_rated = 50 kW, TM = 1500 kg, f0 = 150 N, f1 = 0.5 N/(km/h),
    f2 = 0.04 N/(km/h)^2. At the reference point v = 111.9 km/h, a = 0.50 m/s^2:
      f0 v      = 150 * 111.9                 = 16 785
      f1 v^2    = 0.5 * 12 521.61             =  6 260.805
      f2 v^3    = 0.04 * 1 401 168.159        = 56 046.726 36
      1.03 TM v a = 1.03 * 1500 * 111.9 * 0.5 = 86 442.75
      P_req = 165 535.281 36 / 3600 = 45.982 022 6 kW;  r_max = 45.982 022 6 / 50 = 0.919 640 45
      f_dsc = 0.588 * 0.919 640 45 - 0.510 = 0.030 748 58 -> rounded 0.031 (> 0.010: applied).
    The same vehicle through the parameter file (f1, f2 in SI: 0.5 * 3.6 N/(m/s), 0.04 * 12.96 N/(m/s)^2).
    """
    p_req = wltc.required_power_kw(150.0, 0.5, 0.04, 1500.0, 111.9, 0.50)
    assert p_req == pytest.approx(165535.28136 / 3600.0, rel=1e-12)
    raw = wltc.downscale_factor_from_ratio(p_req / 50.0, wltc.DOWNSCALE[3])
    assert raw == pytest.approx(0.03074858, abs=1e-8)
    assert wltc.applied_downscale_factor(raw) == (0.031, 0.031)

    p = load_vehicle(overrides=["motor.peak_power_w=50000", "vehicle.mass_kg=1500", "road_load.f0_n=150",
                                "road_load.f1_n_per_mps=1.8", "road_load.f2_n_per_mps2=0.5184"])
    d = wltc.downscale_factor(p, 3)
    assert d.p_req_kw == pytest.approx(45.9820226, abs=1e-6)
    assert d.r_max == pytest.approx(0.91964045, abs=1e-8)
    assert d.f_dsc == 0.031 and d.applied


def test_f_dsc_of_the_van_hand_computed() -> None:
    """The van in class 3: f0 = mu m g = 0.015 * 1370 * 9.81 = 201.5955 N, f2 = rho Cd A / 2 / 12.96 =
    1.225 * 0.436 * 2.15 / 2 / 12.96 = 0.044 302 28 N/(km/h)^2, TM = 1370 kg, P_rated = 25.92 kW:
    P_req = (201.5955 * 111.9 + 0.044 302 28 * 111.9^3 + 1.03 * 1370 * 111.9 * 0.5) / 3600 = 45.44 kW,
    r_max = 1.753, f_dsc = 0.588 * 1.753 - 0.510 = 0.521."""
    f0 = 0.015 * 1370 * 9.81
    f2 = 1.225 * 0.436 * 2.15 / 2 / 12.96
    p_req = (f0 * 111.9 + f2 * 111.9**3 + 1.03 * 1370 * 111.9 * 0.5) / 3600
    d = wltc.downscale_factor(load_vehicle(), 3)
    assert d.p_req_kw == pytest.approx(p_req, rel=1e-9)
    assert d.r_max == pytest.approx(p_req / 25.92, rel=1e-9)
    assert d.f_dsc == 0.521
    # class 1: 61.4 km/h at 0.22 m/s^2 needs 11.6 kW, r_max = 0.45 < r0 = 0.978: no downscaling
    d1 = wltc.downscale_factor(load_vehicle(), 1)
    assert d1.r_max < 0.978 and d1.f_dsc == 0.0 and not d1.applied


@pytest.mark.parametrize(("raw", "rounded", "applied"), [
    (0.0104, 0.010, 0.0),     # rounds to 0.010: not above 0.010, no downscaling
    (0.0105, 0.011, 0.011),   # a half rounds up (Python's round(0.0105, 3) gives 0.01)
    (0.01049, 0.010, 0.0),
    (0.0115, 0.012, 0.012),
    (0.5204999, 0.520, 0.520),
    (0.0, 0.0, 0.0),
])
def test_f_dsc_rounding_and_one_percent_rule(raw: float, rounded: float, applied: float) -> None:
    """§8.3: f_dsc rounded mathematically to 3 decimals, applied only if it exceeds 0.010."""
    assert wltc.applied_downscale_factor(raw) == (rounded, applied)


def test_round_half_up() -> None:
    assert wltc.round_half_up(2.5, 0) == 3.0 and round(2.5) == 2
    assert wltc.round_half_up(0.25, 1) == 0.3
    assert wltc.round_half_up(-0.25, 1) == -0.3


# ------------------------------------------------------------------------------- downscaled trace


def _recursion_kph(v: np.ndarray, spec: wltc.DownscaleSpec, f: float) -> np.ndarray:
    """§8.2 written out as the regulation states it: one second after the other."""
    out = v.copy()
    for i in range(spec.t_start_s, spec.t_tip_s):
        a = (v[i + 1] - v[i]) / 3.6
        out[i + 1] = out[i] + a * (1 - f) * 3.6
    f_corr = (out[spec.t_tip_s] - v[spec.t_end_s]) / (v[spec.t_tip_s] - v[spec.t_end_s])
    for i in range(spec.t_tip_s, spec.t_end_s - 1):
        a = (v[i + 1] - v[i]) / 3.6
        out[i + 1] = out[i] + a * f_corr * 3.6
    return out


@pytest.mark.parametrize("name", ["wltc1", "wltc2", "wltc3a", "wltc3b"])
@pytest.mark.parametrize("f", [0.031, 0.2, 0.521, 0.9])
def test_downscaled_trace_matches_the_recursion_and_is_continuous(name: str, f: float) -> None:
    spec = wltc.DOWNSCALE[wltc.WLTC_CYCLES[name]]
    v = load_cycle(name).speed_kph.copy()
    raw = wltc.downscale_speed_kph(v, spec, f, rounded=False)
    out = wltc.downscale_speed_kph(v, spec, f)
    ref = _recursion_kph(v, spec, f)
    section = slice(spec.t_start_s, spec.t_end_s + 1)
    np.testing.assert_allclose(raw[section], ref[section], atol=1e-9)
    np.testing.assert_allclose(out[section], raw[section], atol=0.05 + 1e-9)  # rounded to 0.1 km/h
    # outside the section the trace is the published one; the section's end points are kept
    np.testing.assert_array_equal(out[:spec.t_start_s + 1], v[:spec.t_start_s + 1])
    np.testing.assert_array_equal(out[spec.t_end_s:], v[spec.t_end_s:])
    # continuous: no step at a boundary is larger than the published step there (+ one rounding)
    for t in (spec.t_start_s, spec.t_tip_s, spec.t_end_s - 1):
        assert abs(out[t + 1] - out[t]) <= abs(v[t + 1] - v[t]) + 0.1 + 1e-9
    # lower and never faster than the original inside the section
    assert out[section].max() < v[section].max()
    assert np.all(out[section] >= 0.0)
    # rounded to one decimal
    np.testing.assert_allclose(out[section] * 10.0, np.round(out[section] * 10.0), atol=1e-9)


def test_downscaled_peak_hand_computed() -> None:
    """Class 3 tip: v(1724) = 131.3, v(1533) = 60.0: with f_dsc = 0.521 the peak is
    60.0 + (131.3 - 60.0) * 0.479 = 94.1527 -> 94.2 km/h."""
    a = wltc.adapt_cycle("wltc3b", downscale=0.521)
    assert a.cycle.speed_kph[1724] == pytest.approx(94.2, abs=1e-9)
    assert a.f_dsc == 0.521 and a.v_cap_kph is None


# ---------------------------------------------------------------------------------- capped speed


@pytest.mark.parametrize("name", ["wltc1", "wltc2", "wltc3a", "wltc3b"])
@pytest.mark.parametrize("share", [0.5, 0.75, 0.9, 0.99])
def test_capped_trace_keeps_phase_distances(name: str, share: float) -> None:
    """§9.2: no speed above v_cap; each phase keeps its distance to within half a second at v_cap
    (the added time is rounded to whole seconds); phases below v_cap are unchanged."""
    base = load_cycle(name)
    v_cap = round(share * base.max_speed_mps * 3.6, 1)
    a = wltc.adapt_cycle(name, cap=v_cap)
    assert a.capped_phases
    c = a.cycle
    assert c.max_speed_mps * 3.6 <= v_cap + 1e-9
    before = {(i, p.label): p for i, p in enumerate(base.phases())}
    after = {(i, p.label): p for i, p in enumerate(c.phases())}
    assert before.keys() == after.keys()
    tol_m = 0.5 * v_cap / 3.6
    capped = {p.label for p in a.capped_phases}
    for key, p in before.items():
        q = after[key]
        assert q.distance_m == pytest.approx(p.distance_m, abs=tol_m + 1e-6)
        if key[1] not in capped:
            assert q.t_end_s - q.t_start_s == p.t_end_s - p.t_start_s
            assert q.distance_m == pytest.approx(p.distance_m, abs=1e-9)
    for cp in a.capped_phases:
        # n = round(Δt) with Δt = (d_base - d_cap) / (v_cap / 3.6)
        assert cp.added_s == int(np.floor((cp.distance_base_m - cp.distance_cap_m) / (v_cap / 3.6) + 0.5))
        assert abs(cp.distance_final_m - cp.distance_base_m) <= tol_m + 1e-9
    assert c.duration_s == base.duration_s + sum(cp.added_s for cp in a.capped_phases)


def test_cap_after_downscaling_uses_the_downscaled_distances() -> None:
    """§9 works on the downscaled trace when the cycle is downscaled: the Extra-High phase keeps the
    downscaled phase's distance."""
    dsc = wltc.adapt_cycle("wltc3b", downscale=0.2).cycle
    both = wltc.adapt_cycle("wltc3b", downscale=0.2, cap=100.0).cycle
    d_dsc = {p.label: p.distance_m for p in dsc.phases()}
    d_both = {p.label: p.distance_m for p in both.phases()}
    for label in d_dsc:
        assert d_both[label] == pytest.approx(d_dsc[label], abs=0.5 * 100.0 / 3.6 + 1e-6)
    assert both.max_speed_mps * 3.6 == pytest.approx(100.0)
    assert "f_dsc 0.200" in both.source and "v_cap 100 km/h" in both.source


def test_cap_auto_for_the_van() -> None:
    """Unadapted class 3a tops out at 131.3 km/h, above the van's v_max: 'auto' caps there; after the
    class 3 downscaling (f_dsc 0.521) the trace tops out below v_max and nothing is capped."""
    p = load_vehicle()
    vmax = wltc.v_max_kph(p)
    a = wltc.adapt_cycle("wltc3a", p, cap="auto")
    assert a.v_cap_kph == pytest.approx(vmax, abs=0.05)
    b = wltc.assigned_cycle(p)
    assert b.base == "wltc3a" and b.f_dsc == 0.521 and b.v_cap_kph is None
    assert b.cycle.max_speed_mps * 3.6 < vmax
    assert b.cycle.name == "wltc3a-dsc0.521"
    assert "class 3a" in b.cycle.source and "1800 s" in b.cycle.source


# ------------------------------------------------------------------------------------------ errors


@pytest.mark.parametrize(("kwargs", "msg"), [
    ({"downscale": -0.1}, r"\[0, 1\)"),
    ({"downscale": 1.0}, r"\[0, 1\)"),
    ({"downscale": "lots"}, "auto"),
    ({"cap": -5.0}, "> 0 km/h"),
    ({"cap": 0.0}, "> 0 km/h"),
    ({"cap": 140.0}, "131.3"),
    ({"cap": "fast"}, "auto"),
])
def test_bad_adaptations(kwargs: dict, msg: str) -> None:
    with pytest.raises(TwinInputError, match=msg):
        wltc.adapt_cycle("wltc3b", load_vehicle(), **kwargs)


def test_cap_above_the_downscaled_top_speed_is_an_error() -> None:
    with pytest.raises(TwinInputError, match="downscaled"):
        wltc.adapt_cycle("wltc3b", downscale=0.521, cap=120.0)


@pytest.mark.parametrize("kwargs", [{"downscale": 0.1}, {"cap": 80.0}, {"downscale": "auto"}])
def test_adaptation_on_a_non_wltc_cycle_is_an_error(kwargs: dict) -> None:
    with pytest.raises(TwinInputError, match="WLTC only"):
        wltc.adapt_cycle("nedc", load_vehicle(), **kwargs)


def test_resolve_cycle() -> None:
    p = load_vehicle()
    assert wltc.resolve_cycle("nedc", p) is load_cycle("nedc")
    assert wltc.resolve_cycle("wltc", p).name == wltc.assigned_cycle(p).cycle.name
    assert wltc.resolve_cycle("wltc3b", p, cap="100").max_speed_mps * 3.6 == pytest.approx(100.0)
    with pytest.raises(TwinInputError, match="already adapted"):
        wltc.resolve_cycle("wltc", p, downscale="0.1")
    with pytest.raises(TwinInputError, match="WLTC only"):
        wltc.resolve_cycle("nedc", p, cap="auto")


# --------------------------------------------------------------------------------------------- csv


def test_csv_round_trip(tmp_path) -> None:
    """The written trace reads back as the same cycle (time, speed to 1e-4 km/h, phases)."""
    c = wltc.adapt_cycle("wltc3b", downscale=0.3, cap=90.0).cycle
    path = tmp_path / "adapted.csv"
    path.write_text(wltc.cycle_csv_text(c), encoding="utf-8")
    back = load_cycle(str(path))
    np.testing.assert_array_equal(back.time_s, c.time_s)
    np.testing.assert_allclose(back.speed_kph, c.speed_kph, atol=1e-4)
    assert back.phase == c.phase
