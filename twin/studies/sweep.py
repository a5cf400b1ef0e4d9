"""Consumption against the final-drive ratio, per cycle (the study's Fig. 7), and the best ratio.

A point is *feasible* when the van can follow the whole trace at that ratio
(`summary["trace"]["infeasible_s"] == 0`). A point is *comparable* when its consumption can be set
beside the optimum's: it follows the trace, or (on a cycle no ratio follows) it drives the cycle as well
as any ratio can (`mark_comparable`); every other point is marked *not comparable* in the table and the
figure (its figure is that of a slower, shorter drive). Consumption is the net energy at the
pack terminals per km (what a meter reads); the cells' figure is in `consumption_internal_wh_per_km`.
The study's two axles (`final_ratios` of the study figures: 4.3 and 3.54) are always swept, added to the grid where it
misses them. The optimum of a cycle is the ratio with the least consumption among the feasible points;
an optimum at the end of the grid is marked as such (`optimum_on_edge`: the best ratio may lie beyond).
When no ratio lets the van follow the cycle, the optimum is taken among the ratios that drive it as well
as any can (`optimum_basis` 'closest to the trace'), and the result names the ratio with the fewest
seconds off the trace (`closest_fr`). A point that cannot be followed still carries the
energy of the capped motor torque, which is *less* than following the trace would take: comparing
such points by consumption alone would reward the ratio that falls furthest behind.

The backward model is vectorised across the ratios (`twin.backward.sweep_backward`, one call per
cycle); the forward model runs one task per (cycle, ratio) through an executor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.backward import sweep_backward
from twin.results import require_audit
from twin.gears import resolve_strategy
from twin.config import VehicleParams, load_study_figures
from twin.cycles import Cycle
from twin.errors import TwinInputError
from twin.studies import DEFAULT_SCENE, check_model, new_figure, rows_to_csv, run_model

OUTPUT_FILES = ("sweep.csv", "sweep.json", "sweep.png")
CSV_COLUMNS = ("cycle", "fr", "consumption_wh_per_km", "feasible", "comparable", "infeasible_s",
               "energy_battery_terminal_net_wh", "energy_battery_net_wh", "consumption_internal_wh_per_km",
               "energy_battery_internal_loss_wh", "soc_end", "distance_km", "distance_deficit_m", "study_ratio")
NOT_COMPARABLE = "not comparable"
"""The mark of a point where the van does not follow the trace."""


def point_from_summary(summary: dict[str, Any], fr: float) -> dict[str, Any]:
    """The sweep's record of one run summary."""
    inf_s = float(summary.get("trace", {}).get("infeasible_s", 0.0))
    return {
        "fr": float(fr),
        "consumption_wh_per_km": float(summary["consumption_wh_per_km"]),
        "feasible": inf_s == 0.0,
        "comparable": inf_s == 0.0,  # the cycle's other points decide (mark_comparable)
        "infeasible_s": inf_s,
        "energy_battery_terminal_net_wh": float(summary["energy_battery_terminal_net_wh"]),
        "energy_battery_net_wh": float(summary["energy_battery_net_wh"]),
        "consumption_internal_wh_per_km": float(summary["consumption_internal_wh_per_km"]),
        "energy_battery_internal_loss_wh": float(summary["losses_wh"]["battery"]),
        "study_ratio": False,  # set by run_sweep, which knows the study's axles
        "soc_end": float(summary["soc_end"]),
        "distance_km": float(summary["distance_km"]),
        "distance_deficit_m": float(summary.get("trace", {}).get("distance_deficit_m", 0.0)),
    }


def _forward_point(model: str, params: VehicleParams, cycle: Cycle, fr: float, gear_strategy: str | None,
                   scene: str) -> dict[str, Any]:
    """One sweep point with a time-stepping model (an executor task: pure function of its arguments)."""
    res = run_model(model, params.with_final_ratio(fr), cycle, gear_strategy, scene)
    return point_from_summary(res.summary, fr)


CLOSEST_DISTANCE_TOL_M = 10.0
"""When no ratio follows the whole cycle, ratios count as 'driving the cycle as well as any ratio can'
when they fall short of the trace's distance by at most this much more than the best ratio does."""


def with_study_ratios(final_ratios: Sequence[float], axles: Sequence[float]) -> list[float]:
    """The ratios with the study's axles added where missing, in ascending order if any was added."""
    frs = [float(x) for x in final_ratios]
    missing = [float(x) for x in axles if not any(math.isclose(x, f, abs_tol=1e-9) for f in frs)]
    return sorted(frs + missing) if missing else frs


def on_edge(fr: float | None, grid: Sequence[float]) -> bool:
    """Whether a ratio is the smallest or the largest of a grid of more than one ratio."""
    return fr is not None and len(grid) > 1 and (math.isclose(fr, min(grid), abs_tol=1e-9)
                                                 or math.isclose(fr, max(grid), abs_tol=1e-9))


def optimum(points: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The best ratio of a cycle's points.

    The least consumption among the ratios where the van follows the whole trace. If no ratio does,
    consumption alone would favour a ratio that simply drives slower (a long ratio that tops out
    early covers less distance at lower speed), so the optimum is then taken among the ratios that
    drive the cycle as well as any ratio can: distance deficit within `CLOSEST_DISTANCE_TOL_M` of
    the smallest one.

    Returns:
        ``optimum_fr``, ``optimum_consumption_wh_per_km``, ``optimum_basis`` ('follows the trace' or
        'closest to the trace'), ``n_feasible``, ``closest_fr`` / ``closest_infeasible_s`` (the
        fewest seconds off), and ``note``: a plain sentence.
    """
    feas = [p for p in points if p["feasible"]]
    out: dict[str, Any] = {"optimum_fr": None, "n_feasible": len(feas)}
    if feas:
        best = min(feas, key=lambda p: (p["consumption_wh_per_km"], p["fr"]))
        out["optimum_fr"] = best["fr"]
        out["optimum_consumption_wh_per_km"] = best["consumption_wh_per_km"]
        out["optimum_basis"] = "follows the trace"
        out["note"] = (f"least consumption among the {len(feas)} ratios where the van follows the trace: "
                       f"{best['fr']:g} ({best['consumption_wh_per_km']:.1f} Wh/km)")
        return _edge(out, points)
    least = min(p["infeasible_s"] for p in points)
    closest = min((p for p in points if p["infeasible_s"] == least),
                  key=lambda p: (p["consumption_wh_per_km"], p["fr"]))
    out["closest_fr"] = closest["fr"]
    out["closest_infeasible_s"] = least
    deficits = [p.get("distance_deficit_m", 0.0) for p in points]
    d_min = min(deficits)
    near = [p for p, d in zip(points, deficits) if d <= d_min + CLOSEST_DISTANCE_TOL_M]
    best = min(near, key=lambda p: (p["consumption_wh_per_km"], p["fr"]))
    out["optimum_fr"] = best["fr"]
    out["optimum_consumption_wh_per_km"] = best["consumption_wh_per_km"]
    out["optimum_basis"] = "closest to the trace"
    out["note"] = (f"the van cannot follow this cycle at any of the {len(points)} ratios (at least {least:.0f} s "
                   f"off the trace); among the {len(near)} ratios that drive it as well as any can (distance "
                   f"short by at most {d_min + CLOSEST_DISTANCE_TOL_M:.0f} m), {best['fr']:g} uses least "
                   f"({best['consumption_wh_per_km']:.1f} Wh/km)")
    return _edge(out, points)


def mark_comparable(points: Sequence[dict[str, Any]]) -> None:
    """Set each point's ``comparable``: it follows the trace; or, where no point of the cycle does, its
    distance deficit is within `CLOSEST_DISTANCE_TOL_M` of the smallest (the basis of `optimum`)."""
    if any(p["feasible"] for p in points):
        for p in points:
            p["comparable"] = bool(p["feasible"])
        return
    d_min = min(p.get("distance_deficit_m", 0.0) for p in points)
    for p in points:
        p["comparable"] = p.get("distance_deficit_m", 0.0) <= d_min + CLOSEST_DISTANCE_TOL_M


def _edge(out: dict[str, Any], points: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mark an optimum at the end of the swept grid: the least consumption may lie beyond it."""
    grid = [p["fr"] for p in points]
    out["optimum_on_edge"] = on_edge(out["optimum_fr"], grid)
    if out["optimum_on_edge"]:
        side = "smallest" if math.isclose(out["optimum_fr"], min(grid), abs_tol=1e-9) else "largest"
        out["note"] += (f"; {out['optimum_fr']:g} is the {side} ratio swept (the grid's edge): the best ratio may "
                        "lie beyond it")
    return out


def run_sweep(params: VehicleParams, cycles: Sequence[Cycle], final_ratios: Sequence[float],
              model: str = "backward", gear_strategy: str | None = None, scene: str = DEFAULT_SCENE,
              executor: Any = None) -> dict[str, Any]:
    """Consumption against the final ratio on each cycle.

    Args:
        params: base parameters (their final ratio is replaced by each of `final_ratios`).
        cycles: the cycles.
        final_ratios: the ratios, > 0 (the study's axles are added where missing).
        model: 'backward' (vectorised across ratios) or 'forward' (one executor task per point).
        gear_strategy: None = the parameter file's (auto: R83 gears on NEDC, schedule elsewhere).
        scene: forward model scene.
        executor: for the forward model; None = a local pool on every core.

    Returns:
        ``{"model", "gear_strategy", "final_ratios", "cycles": {name: {"optimum_fr", "points": [...],
        ...optimum details}}}``; points in ratio order as given.
    """
    check_model(model)
    frs = [float(x) for x in final_ratios]
    if not frs or not all(math.isfinite(x) and x > 0.0 for x in frs):
        raise TwinInputError(f"final ratios: need at least one, each finite and > 0, got {frs}")
    axles = [float(x) for x in load_study_figures(params).final_ratios]
    frs = with_study_ratios(frs, axles)
    per_cycle: dict[str, list[dict[str, Any]]] = {}
    strategies: dict[str, str] = {}
    if model == "backward":
        for cyc in cycles:
            summaries = sweep_backward(params, cyc, np.asarray(frs), resolve_strategy(params, cyc, gear_strategy))
            for s in summaries:  # the vectorised path skips run_model: the same audit rule here
                require_audit(s)
            per_cycle[cyc.name] = [point_from_summary(s, fr) for s, fr in zip(summaries, frs)]
            strategies[cyc.name] = summaries[0]["gear_strategy"]
    else:
        from twin.executor import LocalExecutor

        ex = executor if executor is not None else LocalExecutor(desc="sweep")
        strategy_of = {cyc.name: resolve_strategy(params, cyc, gear_strategy) for cyc in cycles}  # parsed once per cycle
        tasks = [(model, params, cyc, fr, strategy_of[cyc.name], scene) for cyc in cycles for fr in frs]
        flat = ex.map(_forward_point, tasks)
        for k, cyc in enumerate(cycles):
            per_cycle[cyc.name] = flat[k * len(frs):(k + 1) * len(frs)]
            strategies[cyc.name] = str(strategy_of[cyc.name])  # 'auto' resolved, as above
    out_cycles = {}
    for cyc in cycles:
        pts = per_cycle[cyc.name]
        for pt in pts:
            pt["study_ratio"] = any(math.isclose(pt["fr"], x, abs_tol=1e-9) for x in axles)
        mark_comparable(pts)
        out_cycles[cyc.name] = {**optimum(pts), "gear_strategy": strategies[cyc.name],
                                "distance_km": cyc.distance_m / 1000.0, "points": pts}
    return {"model": model, "final_ratios": frs, "cycles": out_cycles, "study_final_ratios": axles}


def csv_rows(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per (cycle, ratio)."""
    return [{"cycle": name, **p} for name, c in result["cycles"].items() for p in c["points"]]


def figure(result: dict[str, Any], marks: Sequence[float] | None = None):  # noqa: ANN201
    """Fig. 7: consumption against final ratio per cycle; hollow markers where the van cannot follow the whole
    trace, crosses where it also drives the cycle more slowly than the best ratio (its top speed is lower).
    Dashed lines mark `marks` (None: the study's two axles, `result["study_final_ratios"]`)."""
    from twin.plots import label

    if marks is None:
        marks = result.get("study_final_ratios", ())
    fig, (ax,) = new_figure(height_in=4.2)
    for k, (name, c) in enumerate(result["cycles"].items()):
        color = f"C{k}"
        fr = np.array([p["fr"] for p in c["points"]])
        cons = np.array([p["consumption_wh_per_km"] for p in c["points"]])
        ok = np.array([p["feasible"] for p in c["points"]])
        slower = ~np.array([p.get("comparable", p["feasible"]) for p in c["points"]])
        ax.plot(fr, cons, color=color, lw=1.0, label=name)
        ax.plot(fr[ok], cons[ok], "o", color=color, ms=4)
        ax.plot(fr[~ok & ~slower], cons[~ok & ~slower], "o", mfc="none", color=color, ms=4)
        ax.plot(fr[slower], cons[slower], "x", color=color, ms=5)
        if slower.any():  # the first ratio that is not comparable, named on the plot
            j = int(np.flatnonzero(slower)[0])
            ax.annotate(NOT_COMPARABLE, (fr[j], cons[j]), xytext=(3, -9), textcoords="offset points", fontsize=7,
                        color=color)
        if c["optimum_fr"] is not None:
            ax.plot([c["optimum_fr"]], [c["optimum_consumption_wh_per_km"]], "*", color=color, ms=12)
            if c.get("optimum_on_edge"):
                ax.annotate("optimum at the grid's edge", (c["optimum_fr"], c["optimum_consumption_wh_per_km"]),
                            xytext=(4, 6), textcoords="offset points", fontsize=7, color=color)
    for x in marks:
        ax.axvline(x, color="0.5", lw=0.6, ls="--")
        ax.annotate(f"{x:g}", (x, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                    textcoords="offset points", fontsize=8, color="0.35")
    if marks:
        ax.plot([], [], color="0.5", lw=0.6, ls="--", label="the study's ratios")
    ax.plot([], [], "o", color="0.3", ms=4, label="follows the trace")
    ax.plot([], [], "o", mfc="none", color="0.3", ms=4, label="off the trace where the motor is short,\n"
            "as at every ratio nearby")
    ax.plot([], [], "x", color="0.3", ms=5, label="not comparable: does not follow the trace\n"
            "(drives less, or slower)")
    ax.plot([], [], "*", color="0.3", ms=10, label="optimum (least among the comparable ratios)")
    ax.set_xlabel(label("Final ratio", "-"))
    ax.set_ylabel(label("Consumption at the pack terminals", "Wh/km"))
    ax.set_title(f"Consumption against final ratio ({result['model']} model)")
    ax.grid(alpha=0.3)
    fig.legend(loc="outside right upper", fontsize=8)  # beside the axes: it never covers a curve
    return fig


def write_outputs(out_dir: str | Path, result: dict[str, Any]) -> list[Path]:
    """sweep.csv, sweep.json, sweep.png (each written atomically)."""
    from twin.io import to_json, write_text
    from twin.io import save_figure

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_text(d / "sweep.csv", rows_to_csv(csv_rows(result), CSV_COLUMNS))
    write_text(d / "sweep.json", to_json(result) + "\n")
    save_figure(figure(result), str(d / "sweep.png"))
    return [d / n for n in OUTPUT_FILES]


def format_text(result: dict[str, Any]) -> str:
    """A short table per cycle (every ratio is in the CSV/JSON)."""
    lines = []
    for name, c in result["cycles"].items():
        pts = c["points"]
        lines.append(f"{name} ({c['gear_strategy']} gears, {c['distance_km']:.2f} km): {c['note']}")
        head = ("final ratio", "at the terminals [Wh/km]", "terminals [Wh]", "internal (cells) [Wh/km]",
                "internal loss [Wh]", "SOC end [%]", "cannot follow [s]", "")
        step = max(1, len(pts) // 10)
        shown = {id(p) for p in pts[::step]} | {id(pts[-1])}
        picked = [p for p in pts if id(p) in shown or p.get("study_ratio")
                  or p["fr"] in (c.get("optimum_fr"), c.get("closest_fr"))]
        if len(picked) < len(pts):
            axles = " and ".join(f"{x:g}" for x in result.get("study_final_ratios", ()))
            lines.append(f"  {len(picked)} of {len(pts)} ratios shown, the study's {axles}"
                         " among them (every ratio is in sweep.csv / --json)")
        lines.append("  " + "  ".join(head).rstrip())
        for p in picked:
            marks = []
            if p["fr"] == c.get("optimum_fr"):
                marks.append("optimum, at the grid's edge" if c.get("optimum_on_edge") else "optimum")
            if p.get("study_ratio"):
                marks.append("the study's axle")
            if not p["comparable"]:
                marks.append(f"{NOT_COMPARABLE} (does not follow the trace, {p['distance_deficit_m']:.0f} m short)")
            cells = (f"{p['fr']:.3f}", f"{p['consumption_wh_per_km']:.1f}",
                     f"{p['energy_battery_terminal_net_wh']:.1f}",
                     f"{p['consumption_internal_wh_per_km']:.1f}", f"{p['energy_battery_internal_loss_wh']:.1f}",
                     f"{100 * p['soc_end']:.2f}", f"{p['infeasible_s']:.0f}", "; ".join(marks))
            lines.append(("  " + "  ".join(x.rjust(len(h)) for x, h in zip(cells[:-1], head[:-1]))
                          + "  " + cells[-1]).rstrip())
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- over motor maps


def run_sweep_maps(params_by_map: dict[str, VehicleParams], cycles: Sequence[Cycle], final_ratios: Sequence[float],
                   model: str = "backward", gear_strategy: str | None = None, scene: str = DEFAULT_SCENE,
                   executor: Any = None) -> dict[str, Any]:
    """`run_sweep` once per motor map (`twin.studies.maps`), and the saving of 3.54 over 4.3 as a band across
    the measured maps when both ratios are in `final_ratios`.

    Returns:
        ``{"model", "final_ratios", "maps": {name: {"map_file", "cycles": ...}}, "band": dict | None}``.
    """
    from twin.config import load_study_figures
    from twin.studies import maps

    per = {n: run_sweep(p, cycles, final_ratios, model, gear_strategy, scene, executor)
           for n, p in params_by_map.items()}
    energies = maps.energies_from_sweeps(per)
    first = next(iter(params_by_map.values()))
    return {"model": model, "final_ratios": [float(x) for x in final_ratios],
            "maps": {n: {"map_file": str(params_by_map[n].motor_map_path), "cycles": r["cycles"]}
                     for n, r in per.items()},
            "band": maps.band(energies, load_study_figures(first)) if energies else None}


def csv_rows_maps(result: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per (map, cycle, ratio)."""
    return [{"map": m, **row} for m, r in result["maps"].items() for row in csv_rows(r)]


def figure_maps(result: dict[str, Any], marks: Sequence[float] | None = None):  # noqa: ANN201
    """Consumption against final ratio, one panel per cycle, one line per motor map; dashed lines mark `marks`
    (None: the study's two axles, as `figure` marks them)."""
    from twin.plots import label

    names = list(result["maps"])
    if marks is None:
        marks = result["maps"][names[0]].get("study_final_ratios", ())
    cycles = list(result["maps"][names[0]]["cycles"])
    fig, axes = new_figure(nrows=len(cycles), height_in=2.6)
    for ax, c in zip(axes, cycles):
        for k, n in enumerate(names):
            pts = result["maps"][n]["cycles"][c]["points"]
            ax.plot([p["fr"] for p in pts], [p["consumption_wh_per_km"] for p in pts], "o-", ms=3, lw=1.0,
                    color=f"C{k}", label=n)
        for x in marks:
            ax.axvline(x, color="0.5", lw=0.6, ls="--")
        ax.set_title(f"{c} ({result['model']} model)", fontsize=9)
        ax.set_ylabel(label("Net battery consumption", "Wh/km"))
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(label("Final ratio", "-"))
    axes[0].legend(fontsize=8, loc="best")
    return fig


def write_outputs_maps(out_dir: str | Path, result: dict[str, Any]) -> list[Path]:
    """sweep.csv (a 'map' column first), sweep.json, sweep.png (one panel per cycle, one line per map)."""
    from twin.io import save_figure, to_json, write_text

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_text(d / "sweep.csv", rows_to_csv(csv_rows_maps(result), ("map", *CSV_COLUMNS)))
    write_text(d / "sweep.json", to_json(result) + "\n")
    save_figure(figure_maps(result), str(d / "sweep.png"))
    return [d / n for n in OUTPUT_FILES]


def format_text_maps(result: dict[str, Any]) -> str:
    """Each map's table, then the band."""
    from twin.studies import maps

    parts = []
    for n, r in result["maps"].items():
        parts.append(f"== motor map {n} ({r['map_file']})")
        parts.append(format_text(r))
    if result["band"] is not None:
        parts.append(maps.format_band(result["band"]))
    else:
        parts.append("(no band: the ratios do not include both 4.3 and 3.54)")
    return "\n".join(parts)
