"""`twin run SCENE --cycle NAME`: one cycle through the forward model, the backward model or both."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twin.cli import cycles as cli_cycles
from twin.cli.common import EXIT_ENDED_EARLY, add_vehicle_options, check_outputs, check_scene, load_params_for
from twin.cli.video import add_video_args, check_video_args, render_run_result


RUN_FILES = ("summary.json", "timeseries.csv", "params.yaml", "trajectory.npz")
"""Files that mark a folder as an earlier run folder (replaced whole by --force)."""


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one cycle; print the summary; optionally write the results folder and a video."""
    from pathlib import Path

    from twin import api
    from twin.io import claim_output, to_json, write_run_dir

    if args.model == "backward" and args.scene is None:
        scene = None  # the backward model needs no scene
    else:
        scene = check_scene(args.scene)  # default: the shipped dyno scene
    params = load_params_for(args, str(scene) if scene is not None else None)
    cycle = cli_cycles.cycle_from_args(args, params)
    # every output is claimed before the simulation: bad paths and existing targets cost no run time
    out = check_outputs(args.out, RUN_FILES, args.force)
    if getattr(args, "video", None):
        inside = out is not None and Path(args.video).resolve().parent == out.path.resolve()
        if not inside:  # a video inside --out is covered by the folder's claim
            claim_output(args.video, flag="--video", folder=False, force=args.force)
    check_video_args(args, scene)  # before any simulation: bad video options write nothing
    results = api.run(scene, cycle, params, model=args.model, gear_strategy=args.gears, progress=args.progress)
    summaries = [r.summary for r in results]
    if args.json:
        obj = summaries[0] if len(summaries) == 1 else {"models": summaries,
                                                        "difference": api.difference(summaries[0], summaries[1])}
        print(to_json(obj))
    else:
        from twin.report import format_summaries

        print(format_summaries(summaries, difference=len(summaries) == 2))
        for s in summaries:
            for w in s.get("warnings", []):
                print(f"warning ({s['model']}): {w}", file=sys.stderr)
    if out is not None:
        from twin.plots import run_figures

        write_run_dir(out.tmp, results, params, figures=run_figures())
        out.commit()
        if not args.json:
            print(f"results written to {out.path}/")
    if getattr(args, "video", None):
        fwd = next(r for r in results if r.summary["model"] == "forward")
        render_run_result(args, fwd, params, scene)
    if any(s.get("ended_early") for s in summaries):
        return EXIT_ENDED_EARLY  # a result, but not of the whole cycle: the pack reached its cut-off
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `run` command."""
    from twin.cli.common import examples

    p = subparsers.add_parser(
        "run", help="simulate a driving cycle and report energy, SOC, losses",
        description="Simulate the van on a driving cycle.",
        epilog=examples("twin run dyno --cycle nedc --fr 4.3",
                        "twin run --model backward --cycle nedc",
                        "twin run dyno --cycle wltc3b --fr 3.54 --model both --out runs/w3"))
    p.add_argument("scene", nargs="?", default=None,
                   help="MJCF scene: a shipped one by name (dyno, road) or a path; default dyno (the backward "
                        "model needs none)")
    p.add_argument("--cycle", required=True, help=cli_cycles.CYCLE_HELP)
    cli_cycles.add_cycle_options(p)
    p.add_argument("--model", choices=["forward", "backward", "both"], default="forward",
                   help="forward: MuJoCo with a PI driver (default); backward: quasi-static, vectorised; "
                        "both: side by side with their differences")
    p.add_argument("--progress", action="store_true", help="progress bar for the forward run (stderr)")
    p.add_argument("--gears", metavar="STRATEGY", default=None,
                   help="gear strategy: auto, nedc, schedule, optimal or fixed:N (default: the parameter file's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--out", metavar="DIR", help="write timeseries.csv, summary.json, params.yaml (+ its "
                   "motor_map.csv), plots and (forward) trajectory.npz into this new folder")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder or --video file")
    add_video_args(p)
    add_vehicle_options(p)
    p.set_defaults(func=cmd_run)
    return p
