"""Readable text tables of run summaries (the CLI prints them)."""

from __future__ import annotations

from typing import Any

ROWS: list[tuple[str, str, str]] = [
    ("cycle", "cycle", "s"),
    ("final_ratio", "final ratio", ".3f"),
    ("gear_strategy", "gear strategy", "s"),
    ("duration_s", "duration [s]", ".0f"),
    ("distance_km", "distance [km]", ".3f"),
    ("energy_wheel_positive_wh", "wheel energy, traction [Wh]", ".1f"),
    ("energy_wheel_negative_wh", "wheel energy, braking [Wh]", ".1f"),
    ("energy_battery_terminal_net_wh", "battery energy at the terminals, net [Wh]", ".1f"),
    ("consumption_wh_per_km", "consumption at the terminals [Wh/km]", ".1f"),
    ("energy_battery_net_wh", "internal (cell) energy, net [Wh]", ".1f"),
    ("consumption_internal_wh_per_km", "internal (cell) consumption [Wh/km]", ".1f"),
    ("energy_battery_discharge_wh", "internal (cell) discharge [Wh]", ".1f"),
    ("energy_battery_regen_wh", "internal (cell) regeneration [Wh]", ".1f"),
    ("soc_start", "SOC start [%]", "pct"),
    ("soc_end", "SOC end [%]", "pct"),
    ("losses_wh.driveline", "loss driveline [Wh]", ".1f"),
    ("losses_wh.motor", "loss motor+inverter [Wh]", ".1f"),
    ("losses_wh.battery", "battery internal loss [Wh]", ".1f"),
    ("losses_wh.friction_brake", "friction brakes [Wh]", ".1f"),
    ("audit_residual_pct", "energy audit residual [%]", ".2e"),
    ("trace.infeasible_s", "cannot follow the trace [s]", ".0f"),
    ("backward.trace.max_shortfall_kw", "largest power shortfall [kW]", ".2f"),
    ("backward.trace.max_shortfall_kmh_per_s", "largest shortfall [km/h per s]", ".2f"),
    ("backward.trace.overspeed_s", "above motor speed limit [s]", ".0f"),
    ("forward.trace.rmse_kmh", "speed error RMS [km/h]", ".3f"),
    ("forward.trace.max_error_kmh", "speed error max [km/h]", ".2f"),
    ("forward.trace.time_outside_tolerance_s", "outside the ±2 km/h band [s]", ".1f"),
    ("forward.drive_quality.IWR_pct", "IWR [%]", ".2f"),
    ("forward.drive_quality.RMSSE_kmh", "RMSSE [km/h]", ".3f"),
    ("forward.drive_quality.pass", "GTR 15 drive quality", "pass"),
    ("ended_early.time_s", "ended early at [s] (pack cut-off)", ".1f"),
    ("runtime_s", "run time [s]", ".3f"),
]

NO_DIFFERENCE = {"audit_residual_pct", "runtime_s"}
"""Rows whose difference between the models means nothing: the audit residuals are both rounding
noise, and the run times measure two different programs."""

NO_RELATIVE = {"soc_start", "soc_end", "final_ratio", "duration_s"}
"""Rows where only the absolute difference is shown (a relative one of a percentage or a setting misleads)."""


def _get(d: dict[str, Any], dotted: str) -> Any:
    node: Any = d
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _fmt(x: Any, spec: str) -> str:
    if x is None:
        return "-"
    if spec == "s":
        return str(x)
    if spec == "pct":
        return f"{100.0 * x:.3f}"
    if spec == "pass":
        return "pass" if x else "FAIL"
    try:
        return format(float(x), spec)
    except (TypeError, ValueError):
        return str(x)


def format_summaries(summaries: list[dict[str, Any]], titles: list[str] | None = None,
                     difference: bool = False) -> str:
    """A table with one column per summary (and a difference column for two of them)."""
    titles = titles or [s.get("model", "") for s in summaries]
    rows = []
    for key, name, spec in ROWS:
        vals = [_get(s, key) for s in summaries]
        if all(v is None for v in vals):
            continue
        cells = [_fmt(v, spec) for v in vals]
        if difference and len(vals) == 2:
            a, b = vals
            if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
                    and spec not in ("s", "pass") and key not in NO_DIFFERENCE:
                d = (b - a) * (100.0 if spec == "pct" else 1.0)
                meaningful = key not in NO_RELATIVE and abs(a) > 1e-9 * max(abs(a), abs(b), 1.0)
                rel = f" ({100.0 * (b - a) / abs(a):+.2f} %)" if meaningful and spec != "pct" else ""
                cells.append(f"{d:+.4g}{rel}")
            else:
                cells.append("")
        rows.append([name] + cells)
    head = ["quantity"] + titles + (["difference (2nd - 1st)"] if difference and len(summaries) == 2 else [])
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    out = [line(head), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    return "\n".join(out)
