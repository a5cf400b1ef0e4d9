"""`twin compare --cycle NAME`: both models on one cycle, with the causes of their difference."""

from __future__ import annotations

import argparse
from typing import Any

from twin.cli import cycles as cli_cycles
from twin.cli.common import add_vehicle_options, examples, check_outputs, check_scene, emit, load_params_for


def cmd_compare(args: argparse.Namespace) -> int:
    """Run both models on one cycle and attribute their battery-energy difference."""
    from twin.studies import compare

    scene = check_scene(args.scene)
    params = load_params_for(args, args.scene)
    cycle = cli_cycles.cycle_from_args(args, params)
    by_map = None
    if args.maps is not None:
        from twin.studies import maps

        by_map = maps.params_per_map(params, maps.parse_maps(args.maps))
    out = check_outputs(args.out, compare.OUTPUT_FILES, args.force)
    if by_map is not None:
        res = compare.run_compare_maps(by_map, cycle, scene, args.gears)
        return emit(args, res, compare.format_text_maps(res), out, lambda d: compare.write_outputs_maps(res, d))
    res = compare.run_compare(params, cycle, scene, args.gears)
    public = {k: v for k, v in res.items() if k != "series"}
    return emit(args, public, compare.format_text(res), out, lambda d: compare.write_outputs(res, d))


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `compare` command."""
    from twin.studies.compare import OUTPUT_FILES

    p = subparsers.add_parser("compare", help="forward vs backward on one cycle, with the causes of their difference",
                              description="Run both models on one cycle; split the battery-energy difference into "
                                          "driver deviation, integration step, shift transients, brake blending and "
                                          "rotating inertia (rows add up to the total).",
                              epilog=examples("twin compare --cycle wltc3b --fr 4.3 --out runs/cmp"))
    p.add_argument("--cycle", required=True, help=cli_cycles.CYCLE_HELP)
    cli_cycles.add_cycle_options(p)
    p.add_argument("--scene", default="dyno", help="MJCF scene: a shipped one by name (dyno, road) or a "
                   "path (default dyno)")
    p.add_argument("--gears", metavar="STRATEGY", default=None, help="gear strategy (default: the parameter file's)")
    p.add_argument("--maps", metavar="NAMES", default=None,
                   help="compare on several motor maps: 'all' or a comma list of loss-model, mc_ac25, mc_ac30, mc_ac83 "
                        "(models/van/maps/README.md); compare.csv then has one row per map (default: the parameter "
                        "file's map)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="DIR", help=f"write {', '.join(OUTPUT_FILES)} here")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_compare)
    return p
