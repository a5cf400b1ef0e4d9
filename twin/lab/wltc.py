"""The WLTC as a test lab applies it: class, downscaling and capped speed (UN GTR No. 15, Annex 1).

A homologation lab does not drive a WLTC the vehicle cannot follow. GTR 15 Annex 1 says which cycle a
vehicle drives and how the trace is adapted:

* **class** (§2): by the power-to-mass ratio PMR; class 3 is split by the maximum speed v_max (§3.3);
  every vehicle tested under Annex 8 (pure electric and hybrid) counts as class 3 (§2.3.2);
* **downscaling** (§8): the hardest acceleration of the cycle (and the deceleration after it) is
  scaled down by the factor f_dsc, computed from the power the reference point of the class needs
  against the rated power (§8.3);
* **capped speed** (§9): for a vehicle slower than the cycle, speeds above v_cap are cut to v_cap and
  each capped phase is stretched with seconds at v_cap so that it keeps its distance.

Paragraph numbers follow the GS-TF consolidated text of Annex 1 based on GTR 15 Amendment 5 (see
shared/reference/standards.md and twin/data/cycles/README.md). The constants were checked against the
JRC `wltp` reference implementation (class data `downscale/phases`, `p_max_values`, `factor_coeffs`)
and against the cycle tables: every reference point and every anchor speed below is the value the
builtin trace has at that second (tests/unit/test_wltc_adapt.py checks it).

Quantities named after the regulation are in the regulation's units (km/h, kW, N/(km/h)); the names
say so. The adapted traces are 1 Hz, like the tables they come from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal
from typing import Any

import numpy as np

from twin.config import VehicleParams
from twin.cycles import Cycle, load_cycle
from twin.errors import TwinInputError, param
from twin.units import KPH_TO_MPS, MPS_TO_KPH, W_TO_KW

__all__ = [
    "DOWNSCALE",
    "WLTC_CYCLES",
    "AdaptedTrace",
    "Downscaling",
    "adapt_cycle",
    "assigned_cycle",
    "cap_speed_kph",
    "class_by_pmr",
    "cycle_csv_text",
    "downscale_factor",
    "downscale_speed_kph",
    "pmr_w_per_kg",
    "resolve_cycle",
    "round_half_up",
    "vehicle_report",
    "vehicle_text",
]

# ------------------------------------------------------------------------------------------ constants

#: §2.1-2.3: class 1 if PMR <= 22 W/kg, class 2 if 22 < PMR <= 34 W/kg, class 3 above.
PMR_CLASS_LIMITS_W_PER_KG = (22.0, 34.0)
#: §3.3.1 / §3.3.2: class 3a if v_max < 120 km/h, class 3b if v_max >= 120 km/h.
CLASS3B_MIN_VMAX_KPH = 120.0
#: §8.3: the inertia term of the required power carries the factor 1.03 (rotating masses), as in Annex 2.
KR_INERTIA = 1.03
#: §8.3: f_dsc is rounded mathematically to 3 decimals ...
F_DSC_DECIMALS = 3
#: ... and the cycle is downscaled only if the rounded f_dsc exceeds 0.010 (the "1 % rule").
F_DSC_MIN_APPLIED = 0.010
#: §8.2: the downscaled speeds are rounded to one decimal (km/h), like the cycle tables.
V_DSC_DECIMALS = 1

#: Builtin WLTC cycle -> its class (1, 2 or 3) in the sense of the downscaling tables.
WLTC_CYCLES: dict[str, int] = {"wltc1": 1, "wltc2": 2, "wltc3a": 3, "wltc3b": 3}


@dataclass(frozen=True)
class DownscaleSpec:
    """The downscaling data of one class (§8.2 section boundaries, §8.3 reference point and constants).

    Attributes:
        wltc_class: 1, 2 or 3.
        t_start_s: First second of the acceleration section (its speed is kept).
        t_tip_s: Last second of the acceleration section (the deceleration section starts after it;
            the peak of the section for classes 2 and 3).
        t_end_s: First second after the deceleration section (its speed is kept).
        ref_time_s: The reference second of §8.3 (the largest power demand of the section).
        ref_speed_kph, ref_accel_mps2: Speed and acceleration at the reference second (Table A1/14).
        r0, a1, b1: f_dsc = a1 r_max + b1 for r_max >= r0, else 0 (§8.3, Table A1/15 [table
            number as in Amendment 5; not re-checked]).
        paragraph: Where the section and its formulas are given.
    """

    wltc_class: int
    t_start_s: int
    t_tip_s: int
    t_end_s: int
    ref_time_s: int
    ref_speed_kph: float
    ref_accel_mps2: float
    r0: float
    a1: float
    b1: float
    paragraph: str


#: §8.2.1 (class 1: Medium1, 651-906 s), §8.2.2 (class 2: Extra High2, 1520-1742 s),
#: §8.2.3 (class 3: Extra High3, 1533-1762 s); reference points and constants of §8.3.
#: The anchor speeds of the deceleration formulas (36.7, 90.4, 82.6 km/h) are the speeds at t_end_s.
DOWNSCALE: dict[int, DownscaleSpec] = {
    1: DownscaleSpec(1, 651, 848, 907, 764, 61.4, 0.22, 0.978, 0.680, -0.665, "GTR 15 Annex 1 §8.2.1, §8.3"),
    2: DownscaleSpec(2, 1520, 1725, 1743, 1574, 109.9, 0.36, 0.866, 0.606, -0.525, "GTR 15 Annex 1 §8.2.2, §8.3"),
    3: DownscaleSpec(3, 1533, 1724, 1763, 1566, 111.9, 0.50, 0.867, 0.588, -0.510, "GTR 15 Annex 1 §8.2.3, §8.3"),
}


# ------------------------------------------------------------------------------------------- helpers


def round_half_up(x: float, decimals: int) -> float:
    """Mathematical rounding (halves away from zero) of the decimal text of `x` (GTR 15 §7 of the
    general part: "rounded mathematically"); Python's round() would round halves to even."""
    q = Decimal(1).scaleb(-decimals)
    d = Decimal(repr(float(x))).quantize(q, rounding=ROUND_HALF_UP)
    return float(d)


def driver_mass_kg(params: VehicleParams) -> float:
    """The driver's mass inside the mass in running order (`vehicle.driver_mass_kg`, 75 kg in GTR 15)."""
    return float(params.vehicle.driver_mass_kg)


def rated_power_w(params: VehicleParams) -> float:
    """P_rated of GTR 15: the maximum (net) power of the traction motor, the motor's peak power here.

    The 15 hp of the study are a continuous rating; the regulation's rated power of an electric
    machine is its maximum net power (UN R85), which the twin holds as `motor.peak_power_w`."""
    return float(params.motor.peak_power_w)


def pmr_w_per_kg(params: VehicleParams) -> float:
    """Power-to-mass ratio of §2: P_rated / (m_ro - 75 kg), W/kg.

    The study gives one mass, `vehicle.mass_kg` (1370 kg), the test mass and dyno inertia; as in
    `twin check` it stands in for the mass in running order m_ro. A true m_ro is lower (TM = m_ro
    + 25 kg + options + a share of the payload), so the PMR here is a lower bound."""
    return rated_power_w(params) / (params.vehicle.mass_kg - driver_mass_kg(params))


def class_by_pmr(pmr: float) -> int:
    """WLTC class from the power-to-mass ratio, W/kg (§2.1-2.3): <= 22 -> 1, <= 34 -> 2, else 3."""
    lo, hi = PMR_CLASS_LIMITS_W_PER_KG
    return 1 if pmr <= lo else 2 if pmr <= hi else 3


def class3_subclass(v_max_kph: float) -> str:
    """'3a' for v_max < 120 km/h, '3b' from 120 km/h (§3.3.1, §3.3.2)."""
    return "3b" if v_max_kph >= CLASS3B_MIN_VMAX_KPH else "3a"


def v_max_kph(params: VehicleParams) -> float:
    """v_max of GTR 15 (§3 definitions, Annex 1 §1.2): the highest speed the vehicle can hold, not a
    speed it is artificially limited to. Here the model's loaded top speed over the gears (the largest
    speed at which the motor's envelope still covers the road load, `twin.powertrain.top_speed_mps`)."""
    from twin.powertrain import top_speed_mps
    from twin.components import build_components

    c = build_components(params)
    return max(top_speed_mps(params, float(i), loaded=True) for i in c.ratios) * MPS_TO_KPH


def road_load_kph(params: VehicleParams) -> tuple[float, float, float]:
    """(f0 [N], f1 [N/(km/h)], f2 [N/(km/h)^2]) of the van, the units of §8.3."""
    from twin.components import build_components

    return build_components(params).road.as_kph()


# --------------------------------------------------------------------------------------- downscaling


@dataclass(frozen=True)
class Downscaling:
    """f_dsc of one class for one vehicle (§8.3) and the figures it comes from."""

    wltc_class: int
    p_req_kw: float  # required power at the reference point
    p_rated_kw: float
    r_max: float  # p_req_kw / p_rated_kw
    f_dsc_raw: float  # a1 r_max + b1 (0 below r0)
    f_dsc_rounded: float  # mathematically rounded to 3 decimals
    f_dsc: float  # what is applied: f_dsc_rounded if it exceeds 0.010, else 0
    spec: DownscaleSpec

    @property
    def applied(self) -> bool:
        """True when the cycle is downscaled (f_dsc > 0.010)."""
        return self.f_dsc > 0.0


def required_power_kw(f0: float, f1: float, f2: float, test_mass_kg: float, v_kph: float, a_mps2: float) -> float:
    """§8.3: P_req = ((f0 v + f1 v^2 + f2 v^3) + 1.03 TM v a) / 3600, kW (v in km/h, a in m/s^2,
    f0/f1/f2 in N, N/(km/h), N/(km/h)^2)."""
    return (f0 * v_kph + f1 * v_kph**2 + f2 * v_kph**3 + KR_INERTIA * test_mass_kg * v_kph * a_mps2) / 3600.0


def downscale_factor_from_ratio(r_max: float, spec: DownscaleSpec) -> float:
    """§8.3: f_dsc = a1 r_max + b1 if r_max >= r0, else 0 (unrounded; never negative)."""
    return max(0.0, spec.a1 * r_max + spec.b1) if r_max >= spec.r0 else 0.0


def applied_downscale_factor(f_dsc_raw: float) -> tuple[float, float]:
    """§8.3 rounding and the 1 % rule: (rounded f_dsc, f_dsc applied = rounded if > 0.010 else 0)."""
    rounded = round_half_up(f_dsc_raw, F_DSC_DECIMALS)
    return rounded, (rounded if rounded > F_DSC_MIN_APPLIED else 0.0)


def downscale_factor(params: VehicleParams, wltc_class: int) -> Downscaling:
    """f_dsc of `wltc_class` (1, 2 or 3) for the van (§8.3): r_max = P_req / P_rated at the class's
    reference point, with the road load and the test mass TM (`vehicle.mass_kg`) of the parameters."""
    if wltc_class not in DOWNSCALE:
        raise TwinInputError(f"WLTC class must be 1, 2 or 3, got {wltc_class!r}")
    spec = DOWNSCALE[wltc_class]
    f0, f1, f2 = road_load_kph(params)
    p_req = required_power_kw(f0, f1, f2, params.vehicle.mass_kg, spec.ref_speed_kph, spec.ref_accel_mps2)
    p_rated = rated_power_w(params) * W_TO_KW
    r_max = p_req / p_rated
    raw = downscale_factor_from_ratio(r_max, spec)
    rounded, applied = applied_downscale_factor(raw)
    return Downscaling(wltc_class, p_req, p_rated, r_max, raw, rounded, applied, spec)


def downscale_speed_kph(speed_kph: np.ndarray, spec: DownscaleSpec, f_dsc: float, rounded: bool = True) -> np.ndarray:
    """The downscaled 1 Hz trace (§8.2), rounded to 0.1 km/h (`rounded=False`: before rounding).

    Acceleration section (t_start .. t_tip): v_dsc(i+1) = v_dsc(i) + a_orig(i) (1 - f_dsc) 3.6 with
    a_orig(i) = (v(i+1) - v(i)) / 3.6 and v_dsc(t_start) = v(t_start); deceleration section
    (t_tip .. t_end): the same recursion with the factor f_corr = (v_dsc(t_tip) - v(t_end)) /
    (v(t_tip) - v(t_end)) in place of (1 - f_dsc), so that v_dsc(t_end) = v(t_end). Summed, the
    recursions are the closed forms used here:
    v_dsc = v(t_start) + (1 - f_dsc) (v - v(t_start)) and v_dsc = v(t_end) + f_corr (v - v(t_end)).
    Outside t_start .. t_end the trace is unchanged; both sections meet at t_tip.
    """
    v = np.asarray(speed_kph, dtype=float)
    if not (0.0 <= f_dsc < 1.0):
        raise TwinInputError(f"downscaling factor f_dsc must lie in [0, 1), got {f_dsc:g}")
    if v.size <= spec.t_end_s:
        raise TwinInputError(f"the trace has {v.size} samples; class {spec.wltc_class} downscaling needs "
                             f"{spec.t_end_s + 1} (a 1 Hz WLTC class {spec.wltc_class} trace)")
    out = v.copy()
    s, tip, e = spec.t_start_s, spec.t_tip_s, spec.t_end_s
    out[s:tip + 1] = v[s] + (1.0 - f_dsc) * (v[s:tip + 1] - v[s])
    f_corr = (out[tip] - v[e]) / (v[tip] - v[e])
    out[tip + 1:e + 1] = v[e] + f_corr * (v[tip + 1:e + 1] - v[e])
    if rounded:
        out[s + 1:e] = [round_half_up(x, V_DSC_DECIMALS) for x in out[s + 1:e]]  # the end points are kept
    return out


# ------------------------------------------------------------------------------------------ capping


@dataclass(frozen=True)
class CappedPhase:
    """What §9.2 did to one phase: its distances and the seconds added at v_cap."""

    label: str
    distance_base_m: float  # d of the trace before capping (downscaled if it was)
    distance_cap_m: float  # d of the interim trace (speeds cut to v_cap)
    added_s: int  # n: seconds at v_cap inserted
    distance_final_m: float  # d of the final capped trace


def _phase_runs(labels: tuple[str, ...]) -> list[tuple[str, int, int]]:
    """(label, first index, last index) of each run of equal labels; boundary samples belong to the
    phase that ends there (twin/data/cycles/README.md)."""
    runs, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            runs.append((labels[start], start, i - 1))
            start = i
    return runs


def _trapezoid_1hz_m(v_kph: np.ndarray) -> float:
    """§9.2.1: d = sum (v(i-1) + v(i)) / 2 / 3.6 * 1 s, m, for a 1 Hz trace in km/h."""
    return float(np.sum(0.5 * (v_kph[1:] + v_kph[:-1]))) * KPH_TO_MPS


def cap_speed_kph(speed_kph: np.ndarray, labels: tuple[str, ...], v_cap_kph: float
                  ) -> tuple[np.ndarray, tuple[str, ...], list[CappedPhase]]:
    """The capped-speed trace of §9.2 for a 1 Hz trace with phase labels.

    §9.2.1: the interim trace has every speed above v_cap replaced by v_cap; per phase the distance
    of the trace before capping (d_base) and of the interim trace (d_cap) are compared.
    §9.2.2: Δt = (d_base - d_cap) / (v_cap / 3.6), rounded to the nearest whole second n.
    §9.2.3: n samples at v_cap are inserted after the phase's last sample at v_cap (its last capped
    section is held n seconds longer), so the phase keeps its distance to within half a second at
    v_cap. (The place follows the JRC `gearshift` implementation of the EU transposition, Regulation
    (EU) 2017/1151 Annex XXI Sub-Annex 1 §9; the wording of §9.2.3 was not re-checked here.) Phases that never exceed v_cap are unchanged. The phase of a sample carries on from the
    row labels (the sample ending a phase keeps that phase's label), so a phase's distance is taken
    from the sample before its first row to its last row.
    """
    v = np.asarray(speed_kph, dtype=float)
    if not v_cap_kph > 0.0:
        raise TwinInputError(f"capped speed must be > 0 km/h, got {v_cap_kph:g}")
    pieces: list[np.ndarray] = []
    out_labels: list[str] = []
    report: list[CappedPhase] = []
    for label, i0, i1 in _phase_runs(tuple(labels)):
        seg = v[i0:i1 + 1]
        lo = max(i0 - 1, 0)  # the phase starts at the previous phase's last sample
        if seg.max() <= v_cap_kph:
            pieces.append(seg)
            out_labels.extend([label] * seg.size)
            continue
        base = v[lo:i1 + 1]
        interim = np.minimum(base, v_cap_kph)
        d_base, d_cap = _trapezoid_1hz_m(base), _trapezoid_1hz_m(interim)
        n = int(round_half_up((d_base - d_cap) / (v_cap_kph * KPH_TO_MPS), 0))
        capped = np.minimum(seg, v_cap_kph)
        k = int(np.flatnonzero(seg > v_cap_kph)[-1]) + 1  # after the last capped sample of the phase
        new_seg = np.concatenate([capped[:k], np.full(n, v_cap_kph), capped[k:]])
        pieces.append(new_seg)
        out_labels.extend([label] * new_seg.size)
        head = np.minimum(v[lo:i0], v_cap_kph)  # the shared boundary sample (0 km/h in a WLTC)
        d_final = _trapezoid_1hz_m(np.concatenate([head, new_seg]))
        report.append(CappedPhase(label, d_base, d_cap, n, d_final))
    return np.concatenate(pieces), tuple(out_labels), report


# ---------------------------------------------------------------------------------------- the cycles


@dataclass(frozen=True)
class AdaptedTrace:
    """An adapted WLTC and exactly what was done to it."""

    cycle: Cycle
    base: str  # builtin name, e.g. 'wltc3a'
    f_dsc: float  # 0 = not downscaled
    v_cap_kph: float | None  # None = not capped
    capped_phases: tuple[CappedPhase, ...]


def _wltc_base(cycle_or_name: Cycle | str, what: str) -> tuple[str, Cycle]:
    """The builtin WLTC behind a name or Cycle, or TwinInputError naming `what` (the option)."""
    cyc = load_cycle(cycle_or_name) if isinstance(cycle_or_name, str) else cycle_or_name
    name = cyc.source.removeprefix("builtin:") if cyc.source.startswith("builtin:") else None
    if name not in WLTC_CYCLES:
        raise TwinInputError(f"{what} applies to the WLTC only (wltc1, wltc2, wltc3a, wltc3b), not to cycle "
                             f"{cyc.name!r}")
    return name, cyc


def _auto_or_number(value: str | float | None, flag: str, expects: str) -> str | float | None:
    """None, 'auto', or a number, from an option's text or a number."""
    if value is None or isinstance(value, float | int) and not isinstance(value, bool):
        return None if value is None else float(value)
    text = str(value).strip().lower()
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise TwinInputError(f"{flag} expects 'auto' or {expects}, got {value!r}") from None


def _parse_downscale(value: str | float | None) -> str | float | None:
    return _auto_or_number(value, param("downscale"), "a factor in [0, 1)")


def _parse_cap(value: str | float | None) -> str | float | None:
    return _auto_or_number(value, param("cap"), "a speed in km/h")


def adapt_cycle(cycle: Cycle | str, params: VehicleParams | None = None, downscale: str | float | None = None,
                cap: str | float | None = None) -> AdaptedTrace:
    """A builtin WLTC downscaled (§8) and/or capped (§9) as asked.

    Args:
        cycle: 'wltc1', 'wltc2', 'wltc3a', 'wltc3b' (or 'wltc3'), or that builtin Cycle.
        params: The vehicle; needed for 'auto'.
        downscale: None (as published), 'auto' (f_dsc of §8.3 for the cycle's class and this van,
            with its rounding and 1 % rule) or a factor in [0, 1).
        cap: None, 'auto' (v_cap = the van's v_max when it is below the top speed of the, possibly
            downscaled, trace, §9.1) or a speed in km/h, > 0 and not above the trace's top speed.

    Returns:
        The AdaptedTrace; its Cycle's `name` and `source` say class, f_dsc, v_cap, distance, duration.
    """
    base, cyc = _wltc_base(cycle, f"{param('downscale')}/{param('cap')}" if (downscale, cap) != (None, None) else "adaptation")
    cls = WLTC_CYCLES[base]
    dsc, cp = _parse_downscale(downscale), _parse_cap(cap)
    if (dsc == "auto" or cp == "auto") and params is None:
        raise TwinInputError("'auto' downscaling or capping needs the vehicle parameters")
    v = cyc.speed_kph.copy()
    if len(cyc) != round(cyc.duration_s) + 1:
        raise TwinInputError(f"cycle {cyc.name!r} is not a 1 Hz trace")
    f_dsc = 0.0
    if dsc == "auto":
        f_dsc = downscale_factor(params, cls).f_dsc
    elif dsc is not None:
        if not (0.0 <= dsc < 1.0) or math.isnan(dsc):
            raise TwinInputError(f"{param('downscale')} factor must lie in [0, 1), got {dsc:g}")
        f_dsc = float(dsc)
    if f_dsc > 0.0:
        v = downscale_speed_kph(v, DOWNSCALE[cls], f_dsc)
    top_kph = float(v.max())
    v_cap: float | None = None
    if cp == "auto":
        vmax = round_half_up(v_max_kph(params), 1)
        v_cap = vmax if vmax < top_kph else None
    elif cp is not None:
        if math.isnan(cp) or cp <= 0.0 or cp > top_kph:
            raise TwinInputError(f"{param('cap')} must be > 0 km/h and not above the top speed of the "
                                 f"{'downscaled ' if f_dsc > 0 else ''}{base} trace ({top_kph:.1f} km/h), got {cp:g}")
        v_cap = float(cp)
    labels = cyc.phase
    phases: list[CappedPhase] = []
    if v_cap is not None and v_cap < top_kph:
        v, labels, phases = cap_speed_kph(v, labels, v_cap)
    elif v_cap is not None:
        v_cap = None  # at the top speed nothing is capped
    time_s = np.arange(v.size, dtype=float)
    name = base + (f"-dsc{f_dsc:.3f}" if f_dsc > 0 else "") + (f"-cap{v_cap:g}" if v_cap is not None else "")
    if f_dsc == 0.0 and v_cap is None:
        return AdaptedTrace(cyc, base, 0.0, None, ())
    dist_km = float(np.sum(0.5 * (v[1:] + v[:-1]))) * KPH_TO_MPS / 1000.0
    cls_text = base.removeprefix("wltc")
    source = (f"GTR 15 Annex 1: WLTC class {cls_text}, f_dsc {f_dsc:.3f} (§8), "
              f"v_cap {'none' if v_cap is None else f'{v_cap:g} km/h'} (§9); {v.size - 1} s, {dist_km:.3f} km; "
              f"from {cyc.source}")
    out = Cycle(name=name, time_s=time_s, speed_mps=v * KPH_TO_MPS, phase=labels, source=source)
    return AdaptedTrace(out, base, f_dsc, v_cap, tuple(phases))


def assigned_class(params: VehicleParams, annex8: bool = True) -> str:
    """The WLTC the regulation gives the van: '1', '2', '3a' or '3b'.

    A vehicle tested under Annex 8 (pure electric, as the van) is a class 3 vehicle (§2.3.2) whatever
    its PMR; otherwise the PMR decides (§2.1-2.3). Class 3 splits by v_max (§3.3)."""
    cls = 3 if annex8 else class_by_pmr(pmr_w_per_kg(params))
    return class3_subclass(v_max_kph(params)) if cls == 3 else str(cls)


def assigned_cycle(params: VehicleParams, annex8: bool = True) -> AdaptedTrace:
    """The cycle a lab drives with this van: the assigned class, downscaled (§8.3 'auto') and capped
    (§9 'auto') as GTR 15 Annex 1 prescribes."""
    return adapt_cycle(f"wltc{assigned_class(params, annex8)}", params, downscale="auto", cap="auto")


def resolve_cycle(text: str, params: VehicleParams | None = None, downscale: str | float | None = None,
                  cap: str | float | None = None) -> Cycle:
    """What a `--cycle` option means with `--downscale` and `--cap`: 'wltc' = the assigned, adapted
    cycle (no explicit adaptation allowed with it); a WLTC name with adaptations = that WLTC adapted;
    anything else = `twin.cycles.load_cycle` (adaptations on it are an error)."""
    if text.strip().lower() == "wltc":
        if params is None:
            raise TwinInputError(f"{param('cycle')} wltc needs the vehicle parameters")
        if downscale is not None or cap is not None:
            raise TwinInputError(f"{param('cycle')} wltc is already adapted as GTR 15 prescribes; give {param('downscale')}/{param('cap')} "
                                 "with an explicit WLTC (wltc1, wltc2, wltc3a, wltc3b)")
        return assigned_cycle(params).cycle
    if downscale is None and cap is None:
        return load_cycle(text)
    return adapt_cycle(text, params, downscale, cap).cycle


# -------------------------------------------------------------------------------- text and tables


def vehicle_report(params: VehicleParams) -> dict[str, Any]:
    """The figures of `twin cycles --vehicle`, each with its paragraph of GTR 15 Annex 1."""
    pmr = pmr_w_per_kg(params)
    vmax = v_max_kph(params)
    assigned = assigned_class(params)
    rows = []
    for cls, spec in DOWNSCALE.items():
        d = downscale_factor(params, cls)
        base = {1: "wltc1", 2: "wltc2", 3: f"wltc{class3_subclass(vmax)}"}[cls]
        top = float(adapt_cycle(base, params, downscale="auto").cycle.max_speed_mps * MPS_TO_KPH)
        rows.append({"class": cls, "cycle": base, "reference_time_s": spec.ref_time_s,
                     "reference_speed_kmh": spec.ref_speed_kph, "reference_accel_mps2": spec.ref_accel_mps2,
                     "p_req_kw": d.p_req_kw, "r_max": d.r_max, "r0": spec.r0, "a1": spec.a1, "b1": spec.b1,
                     "f_dsc_raw": d.f_dsc_raw, "f_dsc": d.f_dsc, "downscaled": d.applied,
                     "top_speed_after_downscaling_kmh": top, "capped_speed_applies": vmax < top,
                     "paragraph": spec.paragraph})
    adapted = assigned_cycle(params)
    return {
        "rated_power_kw": rated_power_w(params) * W_TO_KW,
        "mass_for_pmr_kg": params.vehicle.mass_kg - driver_mass_kg(params),
        "test_mass_kg": params.vehicle.mass_kg,
        "pmr_w_per_kg": pmr, "class_by_pmr": class_by_pmr(pmr), "pmr_paragraph": "GTR 15 Annex 1 §2.1-2.3",
        "v_max_kmh": vmax, "v_max_paragraph": "GTR 15 Annex 1 §1.2, §3.3 (sub-class 3a below 120 km/h)",
        "class_assigned": assigned, "class_assigned_paragraph": "GTR 15 Annex 1 §2.3.2 (Annex 8 vehicles are class 3)",
        "downscaling": rows,
        "assigned_cycle": {"name": adapted.cycle.name, "source": adapted.cycle.source, "f_dsc": adapted.f_dsc,
                           "v_cap_kmh": adapted.v_cap_kph, "distance_km": adapted.cycle.distance_m / 1000.0,
                           "duration_s": adapted.cycle.duration_s,
                           "max_speed_kmh": adapted.cycle.max_speed_mps * MPS_TO_KPH,
                           "capped_speed_paragraph": "GTR 15 Annex 1 §9"},
    }


def vehicle_text(params: VehicleParams) -> str:
    """`twin cycles --vehicle` as text."""
    r = vehicle_report(params)
    lines = [
        f"rated power {r['rated_power_kw']:.2f} kW (motor peak), mass in running order less the driver "
        f"{r['mass_for_pmr_kg']:.0f} kg",
        f"power-to-mass ratio {r['pmr_w_per_kg']:.2f} W/kg -> class {r['class_by_pmr']} by PMR ({r['pmr_paragraph']})",
        f"v_max {r['v_max_kmh']:.1f} km/h ({r['v_max_paragraph']})",
        f"class assigned: {r['class_assigned']} ({r['class_assigned_paragraph']})",
        f"downscaling (test mass {r['test_mass_kg']:.0f} kg; P_req = (f0 v + f1 v^2 + f2 v^3 + 1.03 TM v a)/3600):",
        "class  cycle   ref t [s]  v [km/h]  a [m/s2]  P_req [kW]  r_max   r0     a1     b1      f_dsc  "
        "top after [km/h]  capped speed",
    ]
    for row in r["downscaling"]:
        lines.append(
            f"{row['class']:>5}  {row['cycle']:<6}  {row['reference_time_s']:>9}  {row['reference_speed_kmh']:>8.1f}  "
            f"{row['reference_accel_mps2']:>8.2f}  {row['p_req_kw']:>10.2f}  {row['r_max']:.3f}  {row['r0']:.3f}  "
            f"{row['a1']:.3f}  {row['b1']:+.3f}  {row['f_dsc']:.3f}  {row['top_speed_after_downscaling_kmh']:>16.1f}  "
            f"{'applies' if row['capped_speed_applies'] else 'no'}  ({row['paragraph']})")
    a = r["assigned_cycle"]
    lines.append(f"assigned cycle: {a['name']}: {a['source']}")
    lines.append("f_dsc: rounded to 3 decimals, applied only above 0.010 (§8.3); capped speed when v_max is below "
                 "the top speed of the (downscaled) trace (§9.1)")
    return "\n".join(lines)


def cycle_csv_text(cycle: Cycle) -> str:
    """The trace as CSV (time_s, speed_kmh, phase), the builtin format, for a real dyno's driver aid."""
    rows = ["time_s,speed_kmh,phase"]
    for t, v, ph in zip(cycle.time_s, cycle.speed_kph, cycle.phase):
        rows.append(f"{t:g},{round_half_up(v, 4):g},{ph}")
    return "\n".join(rows) + "\n"


def cycle_summary(cycle: Cycle) -> dict[str, Any]:
    """Name, provenance, duration, distance, top speed and phases of a cycle (for `--show`)."""
    return {"name": cycle.name, "source": cycle.source, "duration_s": cycle.duration_s,
            "distance_km": cycle.distance_m / 1000.0, "max_speed_kmh": cycle.max_speed_mps * MPS_TO_KPH,
            "phases": [{"label": p.label, "t_start_s": p.t_start_s, "t_end_s": p.t_end_s,
                        "distance_km": p.distance_m / 1000.0} for p in cycle.phases()]}
