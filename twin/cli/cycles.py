"""`twin cycles`: the built-in driving cycles; the `--cycle`, `--downscale` and `--cap` options every
command that drives a cycle takes (the GTR 15 adaptation itself is `twin.lab.wltc`)."""

from __future__ import annotations

import argparse
from typing import Any

from twin.errors import TwinInputError


def cmd_cycles(args: argparse.Namespace) -> int:
    """List the built-in cycles with duration, distance, speeds and phases."""
    from twin.cycles import list_cycles
    from twin.io import to_json

    if args.vehicle or args.show or args.csv or args.downscale is not None or args.cap is not None:
        from twin.cli.common import load_params_for

        return cycles_command(args, load_params_for)

    rows = list_cycles()
    if args.json:
        print(to_json(rows))
        return 0
    print(f"{'name':<8} {'duration [s]':>12} {'distance [km]':>13} {'max [km/h]':>10} {'mean [km/h]':>11}  phases")
    for r in rows:
        alias = f" (alias {', '.join(r['aliases'])})" if r.get("aliases") else ""
        print(f"{r['name']:<8} {r['duration_s']:>12.0f} {r['distance_km']:>13.3f} {r['max_speed_kmh']:>10.1f} "
              f"{r['mean_speed_kmh']:>11.1f}  {', '.join(r['phases'])}{alias}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `cycles` command."""
    from twin.cli.common import add_vehicle_options, examples

    p = subparsers.add_parser("cycles", help="list the built-in driving cycles; the WLTC GTR 15 assigns the van",
                              epilog=examples("twin cycles --vehicle", "twin cycles --show wltc --csv > wltc.csv",
                                              "twin cycles --show wltc3b --downscale auto --cap 90"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_cycles_command_options(p)
    add_vehicle_options(p)
    p.set_defaults(func=cmd_cycles)
    return p


# ------------------------------------------------------------------- the cycle options of every command

CYCLE_HELP = ("the cycle: nedc, wltc1, wltc2, wltc3a, wltc3b (= wltc3), a CSV path, or wltc = the WLTC that GTR 15 "
              "Annex 1 assigns this van, downscaled and capped as it prescribes")


def add_cycle_options(p: Any) -> None:
    """Add `--downscale auto|F` and `--cap auto|KMH` to an argparse parser that takes `--cycle`."""
    g = p.add_argument_group("WLTC adaptation (GTR 15 Annex 1)")
    g.add_argument("--downscale", metavar="auto|F", default=None,
                   help="downscale a WLTC (§8): auto = f_dsc of §8.3 for this van, or a factor in [0, 1)")
    g.add_argument("--cap", metavar="auto|KMH", default=None,
                   help="capped speed on a WLTC (§9): auto = the van's v_max when the trace is faster, or km/h")


def cycle_from_args(args: Any, params: Any) -> Any:
    """The Cycle that `--cycle` (with `--downscale`/`--cap` where the parser has them) names."""
    from twin.lab.wltc import resolve_cycle

    return resolve_cycle(args.cycle, params, getattr(args, "downscale", None), getattr(args, "cap", None))


def cycles_command(args: Any, load_params: Any) -> int:
    """`twin cycles --vehicle` / `twin cycles --show NAME [--csv] [--downscale ..] [--cap ..]`.

    Args:
        args: the parsed namespace (vehicle, show, csv, json, downscale, cap, and the parameter options).
        load_params: callable(args) -> VehicleParams (the CLI's --params/--set/--fr handling).
    """
    from twin.io import to_json
    from twin.lab.wltc import cycle_csv_text, cycle_summary, resolve_cycle, vehicle_report, vehicle_text

    if args.vehicle:
        if args.show or args.csv:
            raise TwinInputError("--vehicle cannot be combined with --show/--csv")
        params = load_params(args)
        print(to_json(vehicle_report(params)) if args.json else vehicle_text(params))
        return 0
    if not args.show:
        raise TwinInputError("--csv, --downscale and --cap need --show NAME")
    needs_params = args.show.strip().lower() == "wltc" or "auto" in (str(args.downscale).lower(), str(args.cap).lower())
    params = load_params(args) if needs_params else None
    cycle = resolve_cycle(args.show, params, args.downscale, args.cap)
    if args.csv:
        print(cycle_csv_text(cycle), end="")
    elif args.json:
        print(to_json(cycle_summary(cycle)))
    else:
        s = cycle_summary(cycle)
        print(f"{s['name']}: {s['source']}")
        print(f"{s['duration_s']:.0f} s, {s['distance_km']:.3f} km, top {s['max_speed_kmh']:.1f} km/h")
        for ph in s["phases"]:
            print(f"  {ph['label'] or '-':<11} {ph['t_start_s']:>6.0f}-{ph['t_end_s']:<6.0f} s  {ph['distance_km']:.3f} km")
    return 0


def add_cycles_command_options(p: Any) -> None:
    """The options `twin cycles` gains: --vehicle, --show NAME, --csv, and the adaptations."""
    p.add_argument("--vehicle", action="store_true",
                   help="the van's PMR, WLTC class, f_dsc per class, v_max and capped speed (GTR 15 Annex 1)")
    p.add_argument("--show", metavar="NAME", default=None,
                   help="one cycle (a name, a CSV path, or wltc = the assigned, adapted WLTC)")
    p.add_argument("--csv", action="store_true", help="with --show: print the trace as CSV (time_s, speed_kmh, phase)")
    add_cycle_options(p)
