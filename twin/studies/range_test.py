"""Range from full charge by repeating one cycle (in the spirit of the SAE J1634 single-cycle test).

J1634's single-cycle test repeats one schedule from full charge until the vehicle can no longer
follow it. Here the cycle is repeated with the backward model, one repetition per run, each starting
from the state of charge the previous one ended with, until the **battery** stops the van:

* ``under-voltage cut-off``: the terminal voltage would fall below `battery.min_voltage_v`,
* ``over-current``: the current would exceed `battery.max_discharge_current_a`,
* ``power limit``: the pack cannot deliver the power at all (P > E^2 / 4R),
* ``SOC minimum``: the state of charge reaches `battery.soc_min`.

The test ends at the first interval where one of these occurs; the range is the distance of the
completed repetitions plus the distance driven in the last one up to that interval. Seconds where
the *motor* cannot follow the trace (power or speed limit) do not end the test: in this model the
motor envelope does not depend on the pack voltage, so they occur from full charge on (the van
cannot follow the WLTC-3 Extra-High phase at all) and are reported per repetition instead.

Energy: the usable battery energy (UBE, J1634) is the DC energy at the pack terminals up to the
end; the consumption is UBE / range. The cells' energy (E i) is given too.

Between repetitions the SOC is carried exactly; the filtered current i* of the battery model starts
again from 0 (the cycles end at standstill, so it has nearly decayed), and the SOC handed on is the
one at the start of the last interval (standing still: about 1.5 A for 1 s, 4e-4 Ah per repetition).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.config import VehicleParams, apply_overrides
from twin.cycles import Cycle
from twin.errors import TwinInputError, param
from twin.gears import GearStrategy, resolve_strategy
from twin.results import PACK_SOC_TOL, pack_end_flags
from twin.studies import DEFAULT_SCENE, check_model, new_figure, rows_to_csv, run_model
from twin.units import J_TO_WH

OUTPUT_FILES = ("range.csv", "range.json", "range.png")
CSV_COLUMNS = ("fr", "repetition", "completed", "soc_start", "soc_end", "distance_km", "energy_battery_wh",
               "energy_cells_wh", "consumption_wh_per_km", "infeasible_s")
SOC_TOL = PACK_SOC_TOL


battery_end_flags = pack_end_flags  # the one definition of where the pack stops the van (twin.results)


def run_range(params: VehicleParams, cycle: Cycle, model: str = "backward",
              gear_strategy: str | GearStrategy | None = None,
              scene: str = DEFAULT_SCENE, max_repetitions: int = 500) -> dict[str, Any]:
    """Repeat `cycle` from `battery.soc_initial` until the battery stops the van.

    Returns:
        ``range_km``, ``repetitions_completed``, ``partial_distance_km``, ``end_reason``,
        ``end_time_in_repetition_s``, ``usable_energy_wh`` (terminal), ``usable_energy_cells_wh``,
        ``consumption_wh_per_km``, ``soc_end`` and ``repetitions`` (one row each).

    Raises:
        TwinInputError: a cycle without distance, or max_repetitions < 1.
    """
    check_model(model)
    if max_repetitions < 1:
        raise TwinInputError(f"{param('max_repetitions')} must be at least 1, got {max_repetitions}")
    if cycle.distance_m <= 0.0:
        raise TwinInputError(f"cycle '{cycle.name}' covers no distance: no range can be measured")
    b = params.battery
    soc = float(b.soc_initial)
    reps: list[dict[str, Any]] = []
    dist_km = e_term = e_cells = 0.0
    reason, t_end, partial_km = "max repetitions reached", None, 0.0
    strategy = None
    gear_strategy = resolve_strategy(params, cycle, gear_strategy)  # parsed once for every repetition
    for n in range(1, int(max_repetitions) + 1):
        p = params if n == 1 else apply_overrides(params, [f"battery.soc_initial={soc!r}"])
        res = run_model(model, p, cycle, gear_strategy, scene, pack_end="keep")
        s, se = res.summary, res.series
        strategy = s.get("gear_strategy", strategy)
        dt = se["dt_s"]
        flags = battery_end_flags(se, b.soc_min)
        stop = np.zeros(dt.size, dtype=bool)
        for f in flags.values():
            stop |= f
        d_iv_m = se["speed_mps"] * dt
        behind = np.asarray(se.get("infeasible", np.zeros(dt.size)), dtype=bool)
        if stop.any():
            k = int(np.argmax(stop))
            reason = ", ".join(name for name, f in flags.items() if f[k])
            t_end = float(se["time_s"][k])
            partial_km = float(d_iv_m[:k].sum()) / 1000.0
            pe_term = float((se["battery_terminal_power_w"][:k] * dt[:k]).sum()) * J_TO_WH
            pe_cells = float((se["battery_internal_power_w"][:k] * dt[:k]).sum()) * J_TO_WH
            reps.append({"repetition": n, "completed": False, "soc_start": soc,
                         "soc_end": float(se["battery_soc"][k]), "distance_km": partial_km,
                         "energy_battery_wh": pe_term, "energy_cells_wh": pe_cells,
                         "consumption_wh_per_km": pe_term / partial_km if partial_km > 0 else None,
                         "infeasible_s": float(dt[:k][behind[:k]].sum())})
            dist_km += partial_km
            e_term += pe_term
            e_cells += pe_cells
            soc = float(se["battery_soc"][k])
            break
        rep_km = s["distance_km"]
        reps.append({"repetition": n, "completed": True, "soc_start": soc, "soc_end": float(s["soc_end"]),
                     "distance_km": rep_km, "energy_battery_wh": float(s["energy_battery_terminal_net_wh"]),
                     "energy_cells_wh": float(s["energy_battery_net_wh"]),
                     "consumption_wh_per_km": float(s["energy_battery_terminal_net_wh"]) / rep_km,
                     "infeasible_s": float(s["trace"]["infeasible_s"])})
        dist_km += rep_km
        e_term += float(s["energy_battery_terminal_net_wh"])
        e_cells += float(s["energy_battery_net_wh"])
        soc = float(s["soc_end"])
    completed = sum(1 for r in reps if r["completed"])
    return {
        "model": model, "cycle": cycle.name, "fr": float(params.driveline.final_drive_ratio),
        "gear_strategy": strategy, "cycle_distance_km": cycle.distance_m / 1000.0,
        "range_km": dist_km, "repetitions_completed": completed, "partial_distance_km": partial_km,
        "end_reason": reason, "end_time_in_repetition_s": t_end,
        "usable_energy_wh": e_term, "usable_energy_cells_wh": e_cells,
        "consumption_wh_per_km": e_term / dist_km if dist_km > 0 else math.nan,
        "soc_start": float(b.soc_initial), "soc_end": soc,
        "motor_infeasible_s_per_repetition": reps[0]["infeasible_s"] if reps else None,
        "repetitions": reps,
    }


def run_ranges(params: VehicleParams, cycle: Cycle, final_ratios: Sequence[float], **kw: Any) -> dict[str, Any]:
    """`run_range` for each final ratio."""
    return {"cycle": cycle.name,
            "results": [run_range(params.with_final_ratio(fr), cycle, **kw) for fr in final_ratios]}


def figure(result: dict[str, Any]):  # noqa: ANN201
    """SOC at the end of each repetition, per ratio."""
    from twin.plots import label

    fig, (ax,) = new_figure(height_in=3.8)
    for k, r in enumerate(result["results"]):
        x = [0] + [rep["repetition"] for rep in r["repetitions"]]
        y = [100 * r["soc_start"]] + [100 * rep["soc_end"] for rep in r["repetitions"]]
        ax.plot(x, y, "o-", color=f"C{k}", ms=4,
                label=f"fr {r['fr']:g}: {r['range_km']:.1f} km ({r['end_reason']})")
    ax.set_xlabel(label(f"Repetitions of {result['cycle']}", "-"))
    ax.set_ylabel(label("SOC at the end", "%"))
    ax.set_title("Range test (SAE J1634 single-cycle spirit)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def write_outputs(out_dir: str | Path, result: dict[str, Any]) -> list[Path]:
    """range.csv (one row per repetition), range.json, range.png (atomic)."""
    from twin.io import to_json, write_text
    from twin.io import save_figure

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    rows = [{"fr": r["fr"], **rep} for r in result["results"] for rep in r["repetitions"]]
    write_text(d / "range.csv", rows_to_csv(rows, CSV_COLUMNS))
    write_text(d / "range.json", to_json(result) + "\n")
    save_figure(figure(result), str(d / "range.png"))
    return [d / n for n in OUTPUT_FILES]


def format_text(result: dict[str, Any]) -> str:
    """Range, energy per km and SOC per repetition."""
    lines = []
    for r in result["results"]:
        done = [x["distance_km"] for x in r["repetitions"] if x["completed"]]
        per_rep = sum(done) / len(done) if done else r["cycle_distance_km"]
        lines.append(f"{r['cycle']} at final ratio {r['fr']:g} ({r['gear_strategy']} gears): range "
                     f"{r['range_km']:.1f} km = {r['repetitions_completed']} x {per_rep:.3f} km driven "
                     f"(trace {r['cycle_distance_km']:.3f} km) + {r['partial_distance_km']:.3f} km; "
                     f"usable energy {r['usable_energy_wh'] / 1000:.2f} kWh at the terminals, "
                     f"{r['consumption_wh_per_km']:.1f} Wh/km at the terminals (`twin run` reports the cells' net "
                     f"energy)")
        end = (f"ended by the battery: {r['end_reason']} at t = {r['end_time_in_repetition_s']:.0f} s of repetition "
               f"{len(r['repetitions'])}" if r["end_time_in_repetition_s"] is not None else f"ended: {r['end_reason']}")
        lines.append(f"  {end}; the motor cannot follow {r['motor_infeasible_s_per_repetition']:.0f} s of every "
                     f"repetition (not an end-of-test criterion here)")
        socs = ", ".join(f"{100 * rep['soc_end']:.1f}" for rep in r["repetitions"])
        lines.append(f"  SOC at the end of each repetition [%]: {socs}")
    return "\n".join(lines)
