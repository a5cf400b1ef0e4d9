"""What a model run produces, the same for the backward and the forward model.

A `RunResult` holds the time series (one row per interval or control step, columns named with
their units) and the summary; the summary keys are listed in the README ("The summary").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.config import VehicleParams
from twin.lab.metrics import GTR15_IWR_HIGH_PCT, GTR15_IWR_LOW_PCT, GTR15_RMSSE_LIMITS_KMH
from twin.units import MPS_TO_KPH


@dataclass
class RunResult:
    """A run's time series (arrays, one row per interval or control step) and its summary."""

    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    params: VehicleParams | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def timeseries(self):  # noqa: ANN201 - pandas imported lazily
        """The time series as a pandas DataFrame (columns carry their units)."""
        import pandas as pd

        return pd.DataFrame({k: np.asarray(v) for k, v in self.series.items()})


# ------------------------------------------------------------------------------------ the summary
# One schema for both models: the same top-level keys, filled by each model from its own run;
# figures only one model has live in a sub-object named after it ("backward" or "forward").

SUMMARY_KEYS: tuple[str, ...] = (
    "model", "cycle", "cycle_source", "final_ratio", "gear_strategy", "duration_s", "distance_km", "distance_ref_km",
    "energy_wheel_positive_wh", "energy_wheel_negative_wh", "energy_battery_discharge_wh",
    "energy_battery_regen_wh", "energy_battery_net_wh", "energy_battery_terminal_net_wh",
    "consumption_wh_per_km", "consumption_internal_wh_per_km", "soc_start", "soc_end", "losses_wh", "audit", "audit_residual_pct", "trace",
)
"""Top-level keys every summary has, in this order (then the model's own sub-object and `warnings`).

One consumption: `consumption_wh_per_km` is the net energy at the pack terminals per km driven (what a
meter on the pack reads, as on a dyno's power analyser); `consumption_internal_wh_per_km` is the cells'
net energy (E i, terminals + the pack's internal loss R i^2) per km, a named figure of its own."""

LOSS_KEYS: tuple[str, ...] = ("driveline", "motor", "battery", "friction_brake")
TRACE_KEYS: tuple[str, ...] = ("infeasible_s", "first_infeasible_s", "max_behind_kmh", "distance_deficit_m")
"""`trace` of every summary, the same in both models (`cannot_follow`): seconds the van cannot follow the
trace, the first of them, the largest speed deficit while it cannot, and the distance lost."""

FOLLOW_TOL_KMH = 0.5
"""A van at full power that is slower than the trace by more than this cannot follow it. Below it is the
forward driver's tracking noise: on WLTC-1, which the van can drive, its PI driver is at full pedal for
10 s (take-offs and shifts) but never more than 0.5 km/h behind there."""

_SUMMARY_KEYSET, _LOSS_KEYSET, _TRACE_KEYSET = frozenset(SUMMARY_KEYS), frozenset(LOSS_KEYS), frozenset(TRACE_KEYS)

def cannot_follow(time_s: np.ndarray, dt_s: np.ndarray | float, deficit_mps: np.ndarray, at_full_power: np.ndarray,
                  mask: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Where the van cannot follow the trace: the one definition both models use.

    The van cannot follow where it is at full power (the forward driver's pedal at its stop, the backward
    model's full-power catch-up) and still slower than the trace by more than `FOLLOW_TOL_KMH`. Arrays are
    per control step or interval along the last axis (`time_s` its start, `dt_s` its length, `deficit_mps`
    the trace's speed minus the van's, the larger of an interval's two ends), with any leading axes (the
    backward model's rows, one per final ratio). A `mask` given replaces the definition (a backward run
    without the catch-up: the intervals it is short of the trace). Returns the mask and, per row, the
    `trace` figures `infeasible_s`, `first_infeasible_s` (NaN where none) and `max_behind_kmh` (the
    largest deficit where it cannot follow, 0 where none); the distance deficit is the caller's.
    """
    deficit_kmh = np.asarray(deficit_mps) * MPS_TO_KPH
    if mask is None:
        mask = np.asarray(at_full_power, dtype=bool) & (deficit_kmh > FOLLOW_TOL_KMH)
    return mask, {
        "infeasible_s": np.where(mask, dt_s, 0.0).sum(axis=-1),
        "first_infeasible_s": np.where(mask.any(axis=-1), np.asarray(time_s)[np.argmax(mask, axis=-1)], np.nan),
        "max_behind_kmh": np.where(mask, deficit_kmh, 0.0).max(axis=-1, initial=0.0),
    }


AUDIT_LIMIT_PCT: dict[str, float] = {"backward": 0.01, "forward": 0.1}
"""Energy-audit residual above which a run is warned about (the forward model integrates MuJoCo's
shaft dynamics, so its audit closes to the control step's accuracy, not to rounding)."""


def energy_audit(battery_net_wh: float, battery_discharge_wh: float, terms_wh: dict[str, float]) -> dict[str, Any]:
    """The energy audit of a run: the battery's net energy (cells) against the sum of where it went.

    `terms_wh` are the sinks, signed (a source enters negative); the residual is battery minus their
    sum, also as a percentage of the discharge energy.
    """
    residual = battery_net_wh - sum(terms_wh.values())
    return {"terms_wh": dict(terms_wh), "residual_wh": residual,
            "residual_pct": 100.0 * residual / max(abs(battery_discharge_wh), 1e-12)}


def make_summary(common: dict[str, Any], model_only: dict[str, Any]) -> dict[str, Any]:
    """A summary in the shared schema: `common` must hold exactly `SUMMARY_KEYS` (less the audit
    residual, taken from `common["audit"]`), `model_only` goes under the model's name; warnings last."""
    c = dict(common)
    c["audit_residual_pct"] = c["audit"]["residual_pct"]
    if c.keys() != _SUMMARY_KEYSET or c["losses_wh"].keys() != _LOSS_KEYSET or c["trace"].keys() != _TRACE_KEYSET:
        missing = [k for k in SUMMARY_KEYS if k not in c]
        extra = [k for k in c if k not in SUMMARY_KEYS]
        raise RuntimeError(f"summary schema: missing {missing}, unexpected {extra}, losses {sorted(c['losses_wh'])}, "
                           f"trace {sorted(c['trace'])}")
    out = {k: c[k] for k in SUMMARY_KEYS}
    out[c["model"]] = model_only
    out["warnings"] = run_warnings(out)
    return out


def run_warnings(s: dict[str, Any]) -> list[str]:
    """Plain-language warnings of a summary, for either model (the CLI prints them)."""
    w = []
    model = s["model"]
    own = s.get(model, {})
    tr = s["trace"]
    if tr["infeasible_s"] > 0:
        first = tr["first_infeasible_s"]
        at = f" (first at t = {first:.0f} s)" if first is not None else ""
        if model == "backward" and own["trace"]["off_trace_s"] == 0:
            # told to drive the trace as given (no catch-up): it stays on the trace, short of what it asks
            b = own["trace"]
            text = (f"the van is short of what the {s['cycle']} trace asks for {tr['infeasible_s']:.1f} s{at}: up to "
                    f"{b['max_shortfall_kw']:.1f} kW more than it has"
                    + (f", {b['overspeed_s']:.0f} s above the motor speed limit" if b["overspeed_s"] > 0 else "")
                    + "; driven as given (no catch-up), the motor is capped there, so those seconds' energies are "
                      "those of a van that keeps to the trace without the power for it")
        else:
            text = (f"the van cannot follow the {s['cycle']} trace for {tr['infeasible_s']:.1f} s{at}: at full power "
                    f"it is up to {tr['max_behind_kmh']:.1f} km/h slower than the trace (counted where more than "
                    f"{FOLLOW_TOL_KMH:g} km/h) and drives {tr['distance_deficit_m']:.0f} m less")
            if model == "backward":
                b = own["trace"]
                text += (f"; the trace asks up to {b['max_shortfall_kw']:.1f} kW more than the van has"
                         + (f" ({b['overspeed_s']:.0f} s above the motor speed limit)" if b["overspeed_s"] > 0 else "")
                         + ", which no driver can make up; energies are those of the trace it drives")
            else:
                text += "; the trace asks more than the van's power gives, which no driver can make up"
        w.append(text)
    if model == "backward" and own["trace"].get("battery_limit_s", 0) > 0:
        w.append(f"the battery is at a current, voltage or power limit for {own['trace']['battery_limit_s']:.0f} s "
                 f"(in braking the regeneration is cut back to what it takes; the friction brakes brake the rest)")
    if model == "forward":
        ft = own["trace"]
        if not ft["valid"]:
            n = ft["n_events"]
            text = (f"trace outside the GTR 15 tolerance (±2 km/h, ±1 s): {n} excursion{'s' if n != 1 else ''}, "
                    f"longest {ft['longest_event_s']:.1f} s")
            behind = ft.get("behind_events", [])
            in_cannot = sum(e.get("cannot_follow_s", 0.0) for e in behind)
            outside = ft["time_outside_tolerance_s"]
            if tr["infeasible_s"] > 0 and outside > 0 and in_cannot >= outside - 0.1:
                text += ("; all of it below the band where the van cannot follow at full power (above), "
                         "so it is the van's power, not the driver")
            elif in_cannot > 0:
                text += (f"; {in_cannot:.1f} s of the {outside:.1f} s outside are where the van cannot follow "
                         f"at full power (above)")
            w.append(text)
        dq = own["drive_quality"]
        if not dq["pass"]:
            text = (f"drive quality fails GTR 15: IWR {dq['IWR_pct']:.2f} % (limits {GTR15_IWR_LOW_PCT:g}.."
                    f"{GTR15_IWR_HIGH_PCT:+g}), RMSSE {dq['RMSSE_kmh']:.2f} km/h (limit {max(GTR15_RMSSE_LIMITS_KMH):g})")
            own_dq = dq.get("where_it_can_follow")
            if tr["infeasible_s"] > 0 and own_dq is not None:
                verdict = ("passes: the failure is the van's power, not the driver" if own_dq["pass"]
                           else "still fails, so not only the van's power is at fault")
                text += (f"; with the {tr['infeasible_s']:.0f} s it cannot follow taken as driven it has IWR "
                         f"{own_dq['IWR_pct']:.2f} % and RMSSE {own_dq['RMSSE_kmh']:.2f} km/h and {verdict}")
            w.append(text)
    limit = AUDIT_LIMIT_PCT.get(model, 0.1)
    if abs(s["audit_residual_pct"]) > limit:
        w.append(f"energy audit residual {s['audit_residual_pct']:.4f} % exceeds {limit:g} %")
    return w


# ------------------------------------------------------------------------------------ honest ends

AUDIT_ERROR_PCT = 1.0
"""An energy audit whose residual exceeds this (in % of the discharge energy) is not a result: the run
stops with a `SimulationError` naming it (the warning limits above are 100 and 10 times tighter)."""

PACK_SOC_TOL = 1e-9


def pack_end_flags(series: dict[str, np.ndarray], soc_min: float) -> dict[str, np.ndarray]:
    """Per interval or control step: which battery limit stops the van (boolean arrays, by reason).

    The van stops where the pack reaches its cut-off: the terminal voltage would fall below
    `battery.min_voltage_v`, the discharge current would exceed its maximum, the pack cannot deliver the
    power at all, or the state of charge is at `battery.soc_min`. Both models' series carry these flags;
    `twin.api.run` and the range study end a run at the first of them.
    """
    n = np.asarray(series["dt_s"]).size
    get = lambda k, default: np.asarray(series.get(k, np.full(n, default)), dtype=bool)  # noqa: E731
    return {
        "under-voltage cut-off": get("battery_under_voltage", False),
        "over-current": get("battery_over_current", False) & (np.asarray(series["battery_current_a"]) > 0.0),
        "power limit": ~get("battery_feasible", True),
        "SOC minimum": np.asarray(series["battery_soc"]) <= soc_min + PACK_SOC_TOL,
    }


def pack_end(series: dict[str, np.ndarray], soc_min: float) -> tuple[int, str] | None:
    """(index, reasons) of the first interval / step where the pack stops the van, or None."""
    flags = pack_end_flags(series, soc_min)
    stop = np.zeros(np.asarray(series["dt_s"]).size, dtype=bool)
    for f in flags.values():
        stop |= f
    if not stop.any():
        return None
    k = int(np.argmax(stop))
    return k, ", ".join(name for name, f in flags.items() if f[k])


def require_audit(summary: dict[str, Any]) -> None:
    """Raise `SimulationError` when the energy audit misses by more than `AUDIT_ERROR_PCT`."""
    from twin.errors import SimulationError

    res = summary.get("audit_residual_pct")
    if res is not None and not abs(res) <= AUDIT_ERROR_PCT:
        raise SimulationError(
            f"{summary['model']} run on {summary['cycle']} (final ratio {summary['final_ratio']:g}): the energy "
            f"audit misses by {res:+.3g} % of the discharge energy (limit {AUDIT_ERROR_PCT:g} %): the result is "
            f"not physical (check the parameters: the road load, or a pack too empty for the cycle)")
