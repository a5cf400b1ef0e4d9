"""`twin compare`: the forward and backward models on one cycle, and where their difference comes from.

The difference in the cells' net energy (E i, the internal energy: the audit's quantity), forward minus
backward, is split into causes by a chain of
backward runs, each changing one thing towards the forward run, so that the rows add up to the total
exactly (a telescoping sum):

    B0  backward model on the reference trace, 1-s intervals, its own gears       (the backward result)
    B1  backward on the trace the forward driver actually drove, resampled to 1 s -> driver deviation
    B2  the same driven trace at the forward model's control step                -> integration step
    B3  B2 with the forward run's gear sequence (shift timing, torque interruption) -> shift transients
    B4  B3 with the forward run's split between regenerative and friction braking -> brake blending
    F   the forward model                         -> rotating inertia and shaft dynamics (remainder)

B4 differs from B3 only where braking happens: there the backward run is given the regenerative
share the forward run actually achieved (its motor regenerated less where the driver braked hard or
the shift interrupted the driveline). The remainder is what the backward equations cannot see: the
rotor's and shafts' inertia handled by MuJoCo (synchroniser dissipation at shifts, coupling
softness), and the driver's torque ripple within a control step.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from twin.backward import cycle_intervals, run_backward
from twin.config import VehicleParams
from twin.cycles import Cycle
from twin.gears import GearStrategy, resolve_strategy
from twin.physics.braking import regen_fade
from twin.results import RunResult
from twin.units import J_TO_WH, MPS_TO_KPH

ROWS = ("driver deviation from the trace", "integration step", "shift transients", "brake blending",
        "rotating inertia and shaft dynamics (remainder)")
OUTPUT_FILES = ("compare.json", "compare.csv", "compare.png")


def _driven_cycle(forward: RunResult, cycle: Cycle) -> Cycle:
    """The speed trace the forward run drove, sampled at its control steps."""
    s = forward.series
    t = np.append(s["time_s"], s["time_s"][-1] + forward.summary["forward"]["control_dt_s"])
    v = np.append(s["speed_mps"], s["speed_mps"][-1])
    grade = np.interp(t, cycle.time_s, cycle.grade)
    return Cycle(cycle.name, t, np.maximum(v, 0.0), grade=grade, source=f"forward run of {cycle.source}",
                 gears=cycle.gears)


def run_compare(params: VehicleParams, cycle: Cycle, scene: str | Path = "scenes/dyno.xml",
                gear_strategy: str | GearStrategy | None = None) -> dict[str, Any]:
    """Both models on `cycle`, the attribution table and aligned series for plotting."""
    from twin.forward import run_forward

    gear_strategy = resolve_strategy(params, cycle, gear_strategy)  # parsed once: the driven trace keeps the cycle's gears
    fwd = run_forward(params, cycle, scene, gear_strategy, record_trajectory=False)
    b0 = run_backward(params, cycle, gear_strategy)
    driven = _driven_cycle(fwd, cycle)
    b1 = run_backward(params, driven.resample(1.0), gear_strategy, repair=False)
    b2 = run_backward(params, driven, gear_strategy, repair=False)
    gears_fwd = np.asarray(fwd.series["gear"], dtype=int)
    b3 = run_backward(params, driven, gear_strategy, repair=False, gears=gears_fwd)
    # brake blending: the regenerative share the forward run achieved, per control step
    fs = fwd.series
    brake_w = fs["friction_brake_loss_w"]
    regen_w = np.maximum(-np.asarray(fs["motor_power_mech_w"]), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        share_fwd = np.where(brake_w + regen_w > 1.0, regen_w / (brake_w + regen_w), 1.0)
    # regen_scale (0..1) multiplies the backward model's own target share (regen_share x fade at the
    # interval's speed): divide by all of it, or the fade the forward share already contains is applied twice
    target = params.braking.regen_share * regen_fade(cycle_intervals(driven)["speed_mps"], params.braking)
    scale = np.minimum(np.divide(share_fwd, target, out=np.ones_like(share_fwd), where=target > 1e-12), 1.0)
    b4 = run_backward(params, driven, gear_strategy, repair=False, gears=gears_fwd, regen_scale=scale)
    e = {k: r.summary["energy_battery_net_wh"] for k, r in (("B0", b0), ("B1", b1), ("B2", b2), ("B3", b3),
                                                           ("B4", b4), ("F", fwd))}
    chain = ["B0", "B1", "B2", "B3", "B4", "F"]
    rows = [{"cause": name, "energy_wh": e[b] - e[a], "from": a, "to": b}
            for name, a, b in zip(ROWS, chain[:-1], chain[1:])]
    total = e["F"] - e["B0"]
    return {
        "cycle": cycle.name,
        "final_ratio": params.driveline.final_drive_ratio,
        "forward": fwd.summary,
        "backward": b0.summary,
        "difference_wh": total,
        "difference_pct": 100.0 * total / e["B0"] if e["B0"] else float("nan"),
        "attribution": rows,
        "attribution_sum_wh": float(sum(r["energy_wh"] for r in rows)),
        "chain_wh": e,
        "series": _aligned(fwd, b0),
    }


def _aligned(fwd: RunResult, bwd: RunResult) -> dict[str, np.ndarray]:
    """Forward and backward speed, battery power and cumulative energy on the forward time grid."""
    fs, bs = fwd.series, bwd.series
    t = fs["time_s"]
    tb = bs["time_s"] + 0.5 * bs["dt_s"]
    p_b = np.interp(t, tb, bs["battery_internal_power_w"])
    dt_f = fwd.summary["forward"]["control_dt_s"]
    return {
        "time_s": t,
        "speed_ref_mps": fs["speed_ref_mps"],
        "speed_forward_mps": fs["speed_mps"],
        "speed_backward_mps": np.interp(t, tb, bs["speed_mps"]),
        "battery_power_forward_w": fs["battery_internal_power_w"],
        "battery_power_backward_w": p_b,
        "energy_forward_wh": np.cumsum(fs["battery_internal_power_w"]) * dt_f * J_TO_WH,
        "energy_backward_wh": np.interp(t, bs["time_s"] + bs["dt_s"],
                                        np.cumsum(bs["battery_internal_power_w"] * bs["dt_s"]) * J_TO_WH),
    }


def figure(res: dict[str, Any]):  # noqa: ANN201
    """Speed, battery power and cumulative energy of both models."""
    from twin.plots import _figure, label

    s = res["series"]
    fig, (a1, a2, a3) = _figure(3, 2.6)
    t = s["time_s"]
    a1.plot(t, s["speed_ref_mps"] * MPS_TO_KPH, color="0.5", lw=0.8, label="reference")
    a1.plot(t, s["speed_backward_mps"] * MPS_TO_KPH, color="tab:orange", lw=0.8, label="backward")
    a1.plot(t, s["speed_forward_mps"] * MPS_TO_KPH, color="tab:blue", lw=0.8, label="forward")
    a1.set_ylabel(label("Speed", "km/h"))
    a1.legend(loc="upper left")
    a2.plot(t, s["battery_power_backward_w"] / 1e3, color="tab:orange", lw=0.6, label="backward")
    a2.plot(t, s["battery_power_forward_w"] / 1e3, color="tab:blue", lw=0.6, label="forward")
    a2.set_ylabel(label("Battery power", "kW"))
    a3.plot(t, s["energy_backward_wh"], color="tab:orange", label="backward")
    a3.plot(t, s["energy_forward_wh"], color="tab:blue", label="forward")
    a3.set_ylabel(label("Battery energy", "Wh"))
    a3.set_xlabel(label("Time", "s"))
    a3.legend(loc="upper left")
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3)
    a1.set_title(f"{res['cycle']}, final ratio {res['final_ratio']:g}: forward - backward = "
                 f"{res['difference_wh']:+.1f} Wh ({res['difference_pct']:+.2f} %)")
    return fig


def format_text(res: dict[str, Any]) -> str:
    """The attribution table."""
    f, b = res["forward"], res["backward"]
    lines = [f"{res['cycle']}, final ratio {res['final_ratio']:g}",
             "            at the terminals         internal (cells)",
             f"  backward: {b['energy_battery_terminal_net_wh']:9.1f} Wh {b['consumption_wh_per_km']:6.1f} Wh/km  "
             f"{b['energy_battery_net_wh']:9.1f} Wh  ({b['distance_km']:.3f} km)",
             f"  forward:  {f['energy_battery_terminal_net_wh']:9.1f} Wh {f['consumption_wh_per_km']:6.1f} Wh/km  "
             f"{f['energy_battery_net_wh']:9.1f} Wh  ({f['distance_km']:.3f} km)",
             f"  difference forward - backward at the terminals: "
             f"{f['energy_battery_terminal_net_wh'] - b['energy_battery_terminal_net_wh']:+.1f} Wh",
             f"  difference forward - backward, internal (cells): {res['difference_wh']:+.1f} Wh "
             f"({res['difference_pct']:+.2f} %)",
             "  attribution of the internal (cell) difference:"]
    for r in res["attribution"]:
        lines.append(f"    {r['cause']:<50} {r['energy_wh']:+9.2f} Wh")
    lines.append(f"    {'sum':<50} {res['attribution_sum_wh']:+9.2f} Wh")
    return "\n".join(lines)


def write_outputs(res: dict[str, Any], out_dir: Path) -> list[Path]:
    """compare.json, compare.csv (aligned series) and compare.png."""
    import csv
    import io

    from twin.io import save_figure, to_json, write_text

    out_dir.mkdir(parents=True, exist_ok=True)
    obj = {k: v for k, v in res.items() if k != "series"}
    write_text(out_dir / "compare.json", to_json(obj) + "\n")
    s = res["series"]
    buf = io.StringIO()
    w = csv.writer(buf)
    keys = list(s)
    w.writerow(keys)
    for row in zip(*(s[k] for k in keys)):
        w.writerow([f"{x:.6g}" for x in row])
    write_text(out_dir / "compare.csv", buf.getvalue())
    save_figure(figure(res), str(out_dir / "compare.png"))
    return [out_dir / n for n in OUTPUT_FILES]


# ----------------------------------------------------------------------------------------------- over motor maps


def run_compare_maps(params_by_map: dict[str, VehicleParams], cycle: Cycle, scene: str | Path = "scenes/dyno.xml",
                     gear_strategy: str | None = None) -> dict[str, Any]:
    """`run_compare` once per motor map (`twin.studies.maps`); the series are left out."""
    per = {}
    for name, p in params_by_map.items():
        res = run_compare(p, cycle, scene, gear_strategy)
        per[name] = {"map_file": str(p.motor_map_path), **{k: v for k, v in res.items() if k != "series"}}
    first = next(iter(per.values()))
    return {"cycle": cycle.name, "final_ratio": first["final_ratio"], "maps": per}


MAP_COLUMNS = ("map", "backward_wh", "forward_wh", "difference_wh", "difference_pct", *ROWS)


def map_rows(res: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per map: both models' net battery energy, their difference and its attribution."""
    return [{"map": n, "backward_wh": r["backward"]["energy_battery_net_wh"],
             "forward_wh": r["forward"]["energy_battery_net_wh"], "difference_wh": r["difference_wh"],
             "difference_pct": r["difference_pct"], **{a["cause"]: a["energy_wh"] for a in r["attribution"]}}
            for n, r in res["maps"].items()]


def format_text_maps(res: dict[str, Any]) -> str:
    """Each map's attribution table, then one line per map."""
    lines = []
    for n, r in res["maps"].items():
        lines += [f"== motor map {n} ({r['map_file']})", format_text(r)]
    lines.append(f"{res['cycle']}, final ratio {res['final_ratio']:g}: forward - backward net battery energy per map")
    for row in map_rows(res):
        lines.append(f"  {row['map']:<12} backward {row['backward_wh']:9.1f} Wh  forward {row['forward_wh']:9.1f} Wh  "
                     f"difference {row['difference_wh']:+8.1f} Wh ({row['difference_pct']:+.2f} %)")
    return "\n".join(lines)


def write_outputs_maps(res: dict[str, Any], out_dir: Path) -> list[Path]:
    """compare.json (every map), compare.csv (one row per map) and compare.png (the difference per map)."""
    from twin.io import save_figure, to_json, write_text
    from twin.plots import label
    from twin.studies import new_figure, rows_to_csv

    out_dir.mkdir(parents=True, exist_ok=True)
    write_text(out_dir / "compare.json", to_json(res) + "\n")
    rows = map_rows(res)
    write_text(out_dir / "compare.csv", rows_to_csv(rows, MAP_COLUMNS))
    fig, (ax,) = new_figure(width_in=7.0, height_in=3.6)
    bars = ax.bar([r["map"] for r in rows], [r["difference_pct"] for r in rows], color="tab:blue")
    ax.bar_label(bars, fmt="%+.2f", fontsize=8)
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_ylabel(label("Forward - backward", "%"))
    ax.set_title(f"{res['cycle']}, final ratio {res['final_ratio']:g}: net battery energy, forward against backward")
    ax.grid(alpha=0.3, axis="y")
    save_figure(fig, str(out_dir / "compare.png"))
    return [out_dir / n for n in OUTPUT_FILES]
