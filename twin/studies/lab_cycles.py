"""The cycles the study drove against the cycles a test lab would drive (GTR 15 Annex 1), for `twin report`.

The study drove WLTC-2 and WLTC-3 as published. A lab adapts the WLTC to the vehicle: the class the
regulation assigns it, downscaled and capped as Annex 1 prescribes (`twin.lab.wltc`). For each trace this
module runs both models and reports how well the van follows it: the backward model's seconds it cannot
do (and where), the forward driver's time outside the GTR 15 band and the SAE J2951 indices IWR and
RMSSE against their GTR 15 limits.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.lab import wltc
from twin.backward import run_backward
from twin.config import VehicleParams
from twin.cycles import Cycle, load_cycle
from twin.results import FOLLOW_TOL_KMH
from twin.studies import DEFAULT_SCENE

STUDY_CYCLES = ("wltc2", "wltc3b")
"""The WLTCs the study drove as published (Sec. 5: class 2 and class 3)."""


def _phase_at(cycle: Cycle, t_s: float | None) -> str:
    if t_s is None:
        return ""
    k = int(np.clip(np.searchsorted(cycle.time_s, t_s, side="right") - 1, 0, len(cycle.phase) - 1))
    return cycle.phase[k]


def trace_following(params: VehicleParams, cycle: Cycle, label: str, forward: bool = True,
                    scene: str = DEFAULT_SCENE) -> dict[str, Any]:
    """Both models on one trace: where the van cannot follow it, and the forward drive-quality figures."""
    b = run_backward(params, cycle).summary
    row: dict[str, Any] = {
        "label": label, "cycle": cycle.name, "source": cycle.source,
        "distance_km": cycle.distance_m / 1000.0, "max_speed_kmh": float(cycle.speed_kph.max()),
        "backward_infeasible_s": b["trace"]["infeasible_s"],
        "backward_first_infeasible_s": b["trace"]["first_infeasible_s"],
        "backward_first_infeasible_phase": _phase_at(cycle, b["trace"]["first_infeasible_s"]),
        "backward_max_shortfall_kw": b["backward"]["trace"]["max_shortfall_kw"],
        "backward_max_behind_kmh": b["trace"]["max_behind_kmh"],
        "energy_battery_net_wh": b["energy_battery_net_wh"],
    }
    if forward:
        from twin.forward import run_forward

        f = run_forward(params, cycle, scene, record_trajectory=False).summary
        ft, dq = f["forward"]["trace"], f["forward"]["drive_quality"]
        row.update({
            "forward_infeasible_s": f["trace"]["infeasible_s"],
            "forward_time_outside_band_s": ft["time_outside_tolerance_s"],
            "forward_trace_valid": ft["valid"],
            "IWR_pct": dq["IWR_pct"], "RMSSE_kmh": dq["RMSSE_kmh"], "drive_quality_pass": dq["pass"],
        })
    return row


def run_lab_cycles(params: VehicleParams, forward: bool = True, scene: str = DEFAULT_SCENE) -> dict[str, Any]:
    """The study's unadapted WLTCs and the WLTC GTR 15 Annex 1 assigns the van, adapted as it prescribes."""
    adapted = wltc.assigned_cycle(params)
    rows = [trace_following(params, load_cycle(name), f"{name} as published (the study)", forward, scene)
            for name in STUDY_CYCLES]
    rows.append(trace_following(params, adapted.cycle, "assigned by GTR 15 Annex 1", forward, scene))
    return {"vehicle": wltc.vehicle_report(params), "rows": rows,
            "assigned": {"name": adapted.cycle.name, "base": adapted.base, "f_dsc": adapted.f_dsc,
                         "v_cap_kmh": adapted.v_cap_kph}}


def why_text(result: dict[str, Any]) -> str:
    """One sentence, from the numbers, on whether the van follows the assigned cycle and, if not, where."""
    row = result["rows"][-1]
    a = result["assigned"]
    what = (f"{row['cycle']} ({a['base']}, f_dsc {a['f_dsc']:.3f}"
            + (f", capped at {a['v_cap_kmh']:.1f} km/h" if a["v_cap_kmh"] else ", not capped") + ")")
    parts = []
    if row["backward_infeasible_s"] > 0:
        parts.append(
            f"on {what} the backward model still finds {row['backward_infeasible_s']:.0f} s the van cannot follow "
            f"(at full power more than {FOLLOW_TOL_KMH:g} km/h behind), "
            f"first at t = {row['backward_first_infeasible_s']:.0f} s in the {row['backward_first_infeasible_phase']} "
            f"phase (largest power shortfall {row['backward_max_shortfall_kw']:.1f} kW, at most "
            f"{row['backward_max_behind_kmh']:.2f} km/h behind): GTR 15 downscales only the section it names "
            f"(§8.2), not this one")
    else:
        short = row["backward_max_shortfall_kw"]
        parts.append(f"on {what} the backward model finds no second the van cannot follow"
                     + (f" (where the trace asks up to {short:.1f} kW more than the van has, its full-power catch-up "
                        f"stays within {FOLLOW_TOL_KMH:g} km/h of it)" if short > 0.05 else ""))
    if "drive_quality_pass" in row:
        ok = row["drive_quality_pass"] and row["forward_trace_valid"]
        parts.append(
            f"the forward driver {'stays within' if row['forward_time_outside_band_s'] == 0 else 'leaves'} the "
            f"±2 km/h band ({row['forward_time_outside_band_s']:.1f} s outside; "
            f"{row['forward_infeasible_s']:.1f} s it cannot follow), IWR {row['IWR_pct']:.2f} % and "
            f"RMSSE {row['RMSSE_kmh']:.2f} km/h, which {'pass' if ok else 'fail'} GTR 15's limits")
    return "; ".join(parts) + "."
