"""Constant speed for one minute in every gear: energy (Fig. 13) and powertrain efficiency (Fig. 15).

Each point is a 60 s trace at a constant speed, already at speed at t = 0 (samples every second,
t = 0..60 s), on the level, driven by the backward model in one gear (`gear_strategy = "fixed:g"`).
Energy is what a meter on the pack reads (terminal energy V i, as the study measured it); the
cells' energy E i (terminal + R i^2) is given too. Efficiency = wheel energy / terminal energy.

A gear is marked ``overspeed`` when the motor would turn above its speed limit, and ``cannot hold``
when the motor envelope cannot cover the road load at that speed; their energies are null (the capped
torque would not hold the speed). The study's tested gears (Sec. 7.5) are flagged for comparison.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twin import runs
from twin.config import VehicleParams, load_study_figures
from twin.errors import TwinInputError, param
from twin.studies import DEFAULT_SCENE, check_model, new_figure, rows_to_csv

DURATION_S = runs.STEADY_DURATION_S
constant_speed_cycle = runs.constant_speed_cycle  # the trace lives with the run it feeds (twin.runs)
OUTPUT_FILES = ("steady.csv", "steady.json", "steady.png")
CSV_COLUMNS = ("fr", "speed_kmh", "gear", "status", "energy_battery_wh", "energy_cells_wh", "energy_wheel_wh",
               "efficiency", "motor_speed_rpm", "motor_torque_nm", "infeasible_s", "paper_tested")
def steady_point(model: str, params: VehicleParams, speed_kmh: float, gear: int, scene: str = DEFAULT_SCENE,
                 duration_s: float = DURATION_S) -> dict[str, Any]:
    """One (ratio, speed, gear) point: `twin.runs.steady_point` and whether the paper tested that gear."""
    point = runs.steady_point(model, params, speed_kmh, gear, scene, duration_s)
    point["paper_tested"] = int(gear) in load_study_figures(params).gears_by_speed_kph.get(float(speed_kmh), ())
    return point


def _point_task(model: str, params: VehicleParams, fr: float, speed_kmh: float, gear: int, scene: str,
                duration_s: float) -> dict[str, Any]:
    """Executor task: one point (a pure function of its arguments)."""
    return steady_point(model, params.with_final_ratio(fr), speed_kmh, gear, scene, duration_s)


def run_steady(params: VehicleParams, speeds_kmh: Sequence[float], final_ratios: Sequence[float],
               model: str = "backward", scene: str = DEFAULT_SCENE, duration_s: float = DURATION_S,
               executor: Any = None) -> dict[str, Any]:
    """Every (ratio, speed, gear) point, and per (ratio, speed) the gear with the least energy.

    Args:
        params: base parameters.
        speeds_kmh: constant speeds, > 0.
        final_ratios: the ratios.
        model: 'backward' or 'forward'.
        scene: forward model scene.
        duration_s: length of each run (60 s: the study's minute).
        executor: runs the points; None = in process for the backward model, a local pool on every core
            for the forward model.

    Raises:
        TwinInputError: a speed <= 0, an unknown model.
    """
    check_model(model)
    for v in speeds_kmh:
        if not v > 0.0:
            raise TwinInputError(f"{param('speeds_kmh')} must be > 0 km/h, got {v:g}")
    from twin.executor import LocalExecutor, SerialExecutor

    if executor is None:
        executor = SerialExecutor() if model == "backward" else LocalExecutor(desc="steady runs")
    n_gears = len(params.driveline.gear_ratios)
    keys = [(float(fr), float(v), g) for fr in final_ratios for v in speeds_kmh for g in range(1, n_gears + 1)]
    points = executor.map(_point_task, [(model, params, fr, v, g, scene, duration_s) for fr, v, g in keys])
    best = []
    for fr in final_ratios:
        for v in speeds_kmh:
            ok = [r for r in points if r["fr"] == float(fr) and r["speed_kmh"] == float(v) and r["status"] == "ok"]
            b = min(ok, key=lambda r: r["energy_battery_wh"]) if ok else None
            best.append({"fr": float(fr), "speed_kmh": float(v), "gear": b["gear"] if b else None,
                         "energy_battery_wh": b["energy_battery_wh"] if b else None,
                         "efficiency": b["efficiency"] if b else None,
                         "holding_gears": [r["gear"] for r in ok]})
    return {"model": model, "duration_s": float(duration_s), "speeds_kmh": [float(v) for v in speeds_kmh],
            "final_ratios": [float(f) for f in final_ratios], "points": points, "best": best,
            "paper_gears_by_speed_kmh": {f"{k:g}": list(v)
                                         for k, v in load_study_figures(params).gears_by_speed_kph.items()}}


def figure(result: dict[str, Any], which: Sequence[str] = ("energy", "efficiency")):  # noqa: ANN201
    """Fig. 13 ('energy' in the run) and/or Fig. 15 ('efficiency') against speed, per ratio and gear."""
    from twin.plots import label

    fig, axes = new_figure(1, len(which), width_in=10.0 if len(which) > 1 else 7.5, height_in=4.2)
    markers = "os^Dv<>p"
    for k, fr in enumerate(result["final_ratios"]):
        pts = [p for p in result["points"] if p["fr"] == fr and p["status"] == "ok"]
        for g in sorted({p["gear"] for p in pts}):
            pg = [p for p in pts if p["gear"] == g]
            v = [p["speed_kmh"] for p in pg]
            style = dict(color=f"C{k}", marker=markers[(g - 1) % len(markers)], ms=4, lw=0.9,
                         label=f"fr {fr:g}, gear {g}")
            for ax, what in zip(axes, which):
                y = ([p["energy_battery_wh"] for p in pg] if what == "energy"
                     else [100.0 * p["efficiency"] for p in pg])
                ax.plot(v, y, **style)
    for ax, what in zip(axes, which):
        ax.set_xlabel(label("Speed", "km/h"))
        if what == "energy":
            ax.set_ylabel(label(f"Battery energy in {result['duration_s']:g} s", "Wh"))
            ax.set_title("Energy at constant speed (Fig. 13)")
        else:
            ax.set_ylabel(label("Powertrain efficiency, wheel / battery", "%"))
            ax.set_title("Efficiency at constant speed (Fig. 15)")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, ncol=2)
    return fig


def write_outputs(out_dir: str | Path, result: dict[str, Any]) -> list[Path]:
    """steady.csv, steady.json, steady.png (atomic)."""
    from twin.io import to_json, write_text
    from twin.io import save_figure

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_text(d / "steady.csv", rows_to_csv(result["points"], CSV_COLUMNS))
    write_text(d / "steady.json", to_json(result) + "\n")
    save_figure(figure(result), str(d / "steady.png"))
    return [d / n for n in OUTPUT_FILES]


def format_text(result: dict[str, Any]) -> str:
    """One line per (ratio, speed): energy and efficiency in each gear, '-' where the gear cannot hold it."""
    gears = sorted({p["gear"] for p in result["points"]})
    head = "".join(f" {'gear ' + str(g):>17}" for g in gears)
    lines = [f"energy in {result['duration_s']:g} s [Wh] / efficiency wheel/battery [%]; "
             f"'overspeed': motor above its speed limit, 'cannot hold': not enough power",
             f"{'final ratio':>11} {'speed [km/h]':>12}{head}"]
    for fr in result["final_ratios"]:
        for v in result["speeds_kmh"]:
            cells = []
            for g in gears:
                p = next(q for q in result["points"] if q["fr"] == fr and q["speed_kmh"] == v and q["gear"] == g)
                if p["status"] == "ok":
                    cells.append(f" {p['energy_battery_wh']:9.1f} / {100 * p['efficiency']:4.1f}")
                else:
                    cells.append(f" {p['status']:>17}")
            lines.append(f"{fr:11.2f} {v:12.0f}{''.join(cells)}")
    return "\n".join(lines)
