"""`twin cycles`: the built-in driving cycles."""

from __future__ import annotations

import argparse
from typing import Any


def cmd_cycles(args: argparse.Namespace) -> int:
    """List the built-in cycles with duration, distance, speeds and phases."""
    from twin.cycles import list_cycles
    from twin.io import to_json

    if args.vehicle or args.show or args.csv or args.downscale is not None or args.cap is not None:
        from twin.cli.common import load_params_for
        from twin.wltc import cycles_command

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
    from twin import wltc
    from twin.cli.common import add_vehicle_options, examples

    p = subparsers.add_parser("cycles", help="list the built-in driving cycles; the WLTC GTR 15 assigns the van",
                              epilog=examples("twin cycles --vehicle", "twin cycles --show wltc --csv > wltc.csv",
                                              "twin cycles --show wltc3b --downscale auto --cap 90"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    wltc.add_cycles_command_options(p)
    add_vehicle_options(p)
    p.set_defaults(func=cmd_cycles)
    return p
