"""The closing-note table: NEDC, WLTC-2, WLTC-3b at final ratios 4.3 and 3.54, both models.

    python benchmarks/cycle_table.py [--models backward,forward] [--markdown]

Prints the net energy at the pack terminals and per km (the one consumption), the cells' net energy, SOC at the end, seconds the van cannot follow the trace, and for the
forward model the trace metrics (RMS error, time outside the GTR 15 band, IWR, RMSSE).
"""

from __future__ import annotations

import argparse

import twin
from twin.forward import run_forward

CYCLES = ("nedc", "wltc2", "wltc3b")
RATIOS = (4.3, 3.54)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="backward,forward")
    ap.add_argument("--scene", default="scenes/dyno.xml")
    args = ap.parse_args()
    base = twin.load_vehicle()
    head = ("| cycle | fr | model | terminals net [Wh] | Wh/km | cells net [Wh] | SOC end [%] | distance [km] | cannot follow [s] "
            "| behind max [km/h] | RMS err [km/h] | outside band [s] | IWR [%] | RMSSE [km/h] |")
    print(head)
    print("|" + "|".join(["---"] * (head.count("|") - 1)) + "|")
    for name in CYCLES:
        cyc = twin.load_cycle(name)
        for fr in RATIOS:
            p = base.with_final_ratio(fr)
            for model in args.models.split(","):
                if model == "backward":
                    s = twin.run_backward(p, cyc).summary
                    extra = ["-"] * 4
                else:
                    s = run_forward(p, cyc, args.scene, record_trajectory=False).summary
                    tr, dq = s["forward"]["trace"], s["forward"]["drive_quality"]
                    extra = [f"{tr['rmse_kmh']:.2f}", f"{tr['time_outside_tolerance_s']:.1f}", f"{dq['IWR_pct']:.2f}",
                             f"{dq['RMSSE_kmh']:.2f}"]
                tr = s["trace"]
                print(f"| {name} | {fr:g} | {model} | {s['energy_battery_terminal_net_wh']:.1f} | "
                      f"{s['consumption_wh_per_km']:.1f} | {s['energy_battery_net_wh']:.1f} | {100 * s['soc_end']:.2f} | {s['distance_km']:.3f} | {tr['infeasible_s']:.0f} | "
                      f"{tr['max_behind_kmh']:.1f} | " + " | ".join(extra) + " |")


if __name__ == "__main__":
    main()
