"""`twin view [SCENE] --cycle NAME` / `twin view --run DIR`: a forward run in the browser (MuJoCo Studio's web
viewer, `twin.view`).

Without --run the cycle is simulated first exactly as `twin run` does (same options, forward model), then
shown; with --run a saved forward run folder is replayed without simulating. The server binds 127.0.0.1
unless --host names another address (a warning line says that the viewer has no authentication). It runs
until Ctrl-C (exit 130) or SIGTERM (exit 143); the port is closed before the command returns.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twin.cli import cycles as cli_cycles
from twin.cli.common import add_vehicle_options, check_scene, examples, finite_number, int_at_least, load_params_for
from twin.errors import TwinInputError

_RUN_ONLY = ("cycle", "downscale", "cap", "gears", "params", "fr", "progress")


def cmd_view(args: argparse.Namespace) -> int:
    """Serve the run; returns only when stopped (Ctrl-C and SIGTERM unwind through `twin.cli.app.main`)."""
    import twin.render  # noqa: F401 - first: it chooses MUJOCO_GL before mujoco is imported (the replay uses its frames)
    from twin.view import server

    host = args.host
    server.check_listen(host, args.port)  # before any simulation: a busy port or a foreign address costs nothing
    if args.run is not None:
        given = [f"--{k}" for k in _RUN_ONLY if getattr(args, k, None) not in (None, False)]
        if args.overrides:
            given.append("--set")
        if given:
            raise TwinInputError(f"--run replays a saved run with its own parameters and cycle; {', '.join(given)} "
                                 "does not apply")
        from twin.io import resolve_scene
        from twin.view import replay_from_run_dir

        replay, params, summary = replay_from_run_dir(args.run)
        if args.scene is not None:
            scene = check_scene(args.scene)
        else:
            scene = resolve_scene(summary.get("forward", {}).get("scene"), replay_folder(args.run))
        title = f"{params.name}: {summary.get('cycle', '?')}, final ratio {summary.get('final_ratio', '?')}"
    else:
        if args.cycle is None:
            raise TwinInputError("give --cycle NAME to simulate a run, or --run DIR to replay a saved one")
        from twin import api
        from twin.view import replay_from_result

        scene = check_scene(args.scene)
        params = load_params_for(args, str(scene))
        cycle = cli_cycles.cycle_from_args(args, params)
        result = api.run(scene, cycle, params, model="forward", gear_strategy=args.gears, progress=args.progress)[0]
        replay = replay_from_result(result, params)
        title = f"{params.name}: {result.summary.get('cycle', '?')}, final ratio {params.driveline.final_drive_ratio:g}"
    if args.at is not None and not replay.start_s <= args.at <= replay.end_s:
        raise TwinInputError(f"--at {args.at:g} is outside the run ({replay.start_s:g}..{replay.end_s:g} s)")
    if not server.is_loopback(host):
        print(f"twin view: warning: serving on {host}, not on 127.0.0.1: the viewer has no authentication or "
              "encryption; anyone who can reach this address can watch the run", file=sys.stderr)
    from twin.view import open_view

    def ready(info: Any) -> None:
        shown = f"[{info.host}]" if ":" in info.host else info.host
        print(f"twin view: serving {title} on http://{shown}:{info.port}/ (stop with Ctrl-C)", flush=True)

    open_view(replay, scene, params, host=host, port=args.port, at_s=args.at, playing=not args.paused,
              speed=args.speed, title=title, on_ready=ready)
    return 0


def replay_folder(run: str) -> Any:
    """The folder that holds the trajectory of a run folder (itself, or its forward/ sub-folder)."""
    from twin.io import find_trajectory

    return find_trajectory(run).parent


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `view` command."""
    p = subparsers.add_parser(
        "view", help="watch a forward run in the browser (MuJoCo Studio web viewer), live or from a run folder",
        description="Show a forward run in MuJoCo Studio's web viewer: the van on the rollers, with panels for "
                    "the speed against the trace and its tolerance band, battery power, SOC, gear and the "
                    "motor's operating point on its efficiency map; a time slider, play/pause, play speed and "
                    "a jump to the first second the van cannot follow. Without --run the cycle is simulated "
                    "first (as `twin run` does); with --run a saved run folder is replayed. Open the printed "
                    "address in a browser (over SSH: ssh -L PORT:127.0.0.1:PORT HOST, then http://127.0.0.1:PORT/ "
                    "on your machine). The server has no authentication: it listens on 127.0.0.1 unless --host "
                    "says otherwise.",
        epilog=examples("twin view dyno --cycle wltc1 --fr 4.3", "twin view --run runs/nedc --port 8123",
                        "twin view --run runs/nedc --at 1065 --paused"))
    p.add_argument("scene", nargs="?", default=None,
                   help="MJCF scene: a shipped one by name (dyno, road) or a path; default dyno (with --run: the "
                        "scene recorded in the run)")
    p.add_argument("--run", metavar="DIR", help="replay this forward run folder (twin run ... --out DIR) without "
                   "simulating")
    p.add_argument("--cycle", help=cli_cycles.CYCLE_HELP + " (not with --run)")
    cli_cycles.add_cycle_options(p)
    p.add_argument("--gears", metavar="STRATEGY", default=None,
                   help="gear strategy: auto, nedc, schedule, optimal or fixed:N (default: the parameter file's)")
    p.add_argument("--progress", action="store_true", help="progress bar for the forward run (stderr)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, this machine "
                   "only; another address prints a warning: the viewer has no authentication)")
    p.add_argument("--port", type=int_at_least(0, "--port", 65535), default=0,
                   help="port (default 0: the first free one from 8080)")
    p.add_argument("--at", type=finite_number("--at"), metavar="S", help="start at this cycle time [s]")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument("--speed", type=finite_number("--speed", positive=True), default=1.0,
                   help="play speed, cycle seconds per second (default 1)")
    add_vehicle_options(p)
    p.set_defaults(func=cmd_view)
    return p
