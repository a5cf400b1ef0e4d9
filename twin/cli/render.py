"""`twin render RUN_DIR`: render a forward run saved with `twin run ... --out RUN_DIR` without simulating again.

The run folder is read through `twin.io` (trajectory.npz, summary.json, params.yaml); the video
options and their checks are those of `twin run --video` (`twin.cli.video`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from twin.cli.common import examples
from twin.cli.video import add_video_args, render_record, video_settings
from twin.errors import TwinInputError


def cmd_render(args: argparse.Namespace) -> int:
    """Render a saved forward run to an MP4."""
    from twin.io import find_trajectory, load_run_params, read_summary, resolve_scene

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise TwinInputError(f"run folder '{run_dir}' does not exist")
    traj = find_trajectory(run_dir)
    folder = traj.parent
    summary = read_summary(folder)
    if summary.get("model") not in (None, "forward"):
        raise TwinInputError(f"'{folder}' holds a {summary['model']} run; a video needs the forward model")
    from twin.resources import scene_path

    scene = scene_path(args.scene) if getattr(args, "scene", None) else resolve_scene(summary.get("forward", {}).get("scene"), folder)
    if getattr(args, "video", None) is None:
        args.video = str(run_dir / "video.mp4")
    from twin.io import claim_output

    claim_output(args.video, flag="--video", folder=False, force=args.force)  # before any rendering
    params = load_run_params(folder)
    from twin import render

    record = render.RunRecord.from_npz(traj, summary, vehicle=params.name)
    settings = video_settings(args, scene, record.start_s, record.end_s)
    render.require_gl()
    render_record(args.video, scene, params, record, settings)
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the `render` command. It takes no vehicle-parameter options, on purpose: a re-render uses the
    parameters saved with the run."""
    p = subparsers.add_parser(
        "render", help="render a saved forward run (twin run ... --out DIR) as an MP4 video",
        description="Render a forward run saved with `twin run ... --out RUN_DIR` (trajectory.npz, params.yaml, "
                    "summary.json) to an H.264 MP4 without simulating again.",
        epilog=examples("twin render runs/nedc --video nedc.mp4",
                        "twin render runs/nedc --video eudc.mp4 --start 780 --camera wheel_closeup --speedup 4",
                        "twin render runs/nedc --video quick.mp4 --size 640x360 --quality draft",
                        note="of a run saved by: twin run dyno --cycle nedc --out runs/nedc"))
    p.add_argument("run_dir", metavar="RUN_DIR", help="results folder of a forward run")
    p.add_argument("--scene", metavar="MJCF", help="scene to render in (default: the one recorded in summary.json)")
    add_video_args(p, video_help="the MP4 to write (default RUN_DIR/video.mp4)")
    p.add_argument("--force", action="store_true", help="replace an existing video file")
    p.set_defaults(func=cmd_render)
    return p
