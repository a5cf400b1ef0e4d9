"""The video options shared by `twin run --video` and `twin render`, their checks, and the rendering call.

`twin run SCENE --cycle NEDC --video run.mp4` renders the forward run it has just simulated
(`check_video_args` before the simulation, `render_run_result` after it); `twin render RUN_DIR`
(`twin.cli.render`) renders a saved run with `video_settings` and `render_record`.

Nothing here imports mujoco at module level: `twin.render` (which chooses the OpenGL backend before
importing mujoco) is imported only when a video is asked for. Every user error is one `TwinInputError` line.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from twin.cli.common import first_line, number
from twin.cli.flags import with_flags
from twin.errors import TwinInputError

__all__ = ["add_video_args", "check_video_args", "render_record", "render_run_result", "video_settings"]

_SIZE_DEFAULT = "1280x720"  # twin.render.DEFAULT_SIZE (kept literal: building the parser must not import mujoco)
_QUALITIES = ("draft", "final")


def _speedup(text: str) -> float | None:
    if text.strip().lower() == "auto":
        return None
    return number("--speedup")(text)


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().replace("×", "x").split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size expects WIDTHxHEIGHT in pixels, e.g. 1280x720, "
                                         f"got {text!r}") from None
    return w, h


def add_video_args(parser: argparse.ArgumentParser, video_help: str | None = None) -> None:
    """Add --video, --camera, --size, --fps, --speedup, --start, --end, --quality, --no-overlay, --spin.

    Defaults are left as None and filled in by `check_video_args` from `twin.render`, so building
    the parser stays free of mujoco.

    Args:
        parser: the (sub-)command's parser.
        video_help: help text of --video (the default says it renders the run just simulated).
    """
    g = parser.add_argument_group("video (forward model; rendered off-screen, EGL or OSMesa)")
    g.add_argument("--video", metavar="PATH.mp4",
                   help=video_help or "render the forward run to this H.264 MP4 (yuv420p, plays in browsers)")
    g.add_argument("--camera", metavar="NAME",
                   help="a camera of the scene (dyno: front_quarter, wheel_closeup, top, side, rear_quarter, chase), "
                        "or orbit (free camera slowly circling the van) or track (free camera following the "
                        "chassis); default orbit")
    g.add_argument("--size", metavar="WxH", type=_size,
                   help=f"frame size in pixels, even, at most the scene's off-screen buffer; default {_SIZE_DEFAULT}")
    g.add_argument("--fps", type=number("--fps"), metavar="N", help="frames per second of the video; default 30")
    g.add_argument("--speedup", type=_speedup, metavar="K",
                   help="time-lapse: K seconds of cycle per second of video; default auto = the smallest of 1, 2, "
                        "3, 4, 5, 6, 8, 10, 12, 15, 20, ... that keeps the video <= 2 min (NEDC: 10, WLTC: 15)")
    g.add_argument("--start", type=number("--start"), metavar="S",
                   help="first second of the cycle to show; default the start of the run")
    g.add_argument("--end", type=number("--end"), metavar="S",
                   help="last second of the cycle (not included); default the end of the run")
    g.add_argument("--quality", choices=_QUALITIES,
                   help="draft (default): no anti-aliasing, no shadows, a whole NEDC at 1280x720 in ~2 min on "
                        "2 CPU cores; final: 2x MSAA and shadows, ~4x slower with software OpenGL")
    g.add_argument("--no-overlay", dest="overlay", action="store_false", default=True,
                   help="leave out the data panels (speed trace, efficiency map, state)")
    g.add_argument("--spin", choices=("realtime", "cycle"),
                   help="realtime (default): in a time-lapse (speedup > 1), wheels and rollers turn at their "
                        "real speed (angles / speedup) instead of flickering; cycle: their true angles")


def _scene_info(scene_path: str | Path) -> tuple[list[str], int, int]:
    """(camera names incl. the free ones, off-screen width, height) of a scene, without compiling it."""
    from twin import render  # first: chooses the OpenGL backend before mujoco is imported
    from twin.forward.sim import read_scene_spec

    spec, _ = read_scene_spec(scene_path)
    names = [c.name for c in spec.cameras if c.name] + list(render.FREE_CAMERAS)
    glob = spec.visual.global_
    return names, int(glob.offwidth), int(glob.offheight)


@with_flags
def video_settings(args: argparse.Namespace, scene_path: str | Path, run_start_s: float | None = None,
              run_end_s: float | None = None):  # noqa: ANN202 - twin.render.VideoSettings
    """Validated `VideoSettings` from the parsed options (TwinInputError on any bad value)."""
    from twin import render

    video = Path(args.video)  # claimed by the command (twin.io.claim_output) before this check
    render.check_video_path(video)
    cameras, buf_w, buf_h = _scene_info(scene_path)
    width, height = getattr(args, "size", None) or render.DEFAULT_SIZE
    settings = render.VideoSettings(camera=getattr(args, "camera", None) or render.DEFAULT_CAMERA,
                                    width=width, height=height,
                                    fps=render.DEFAULT_FPS if getattr(args, "fps", None) is None else float(args.fps),
                                    speedup=getattr(args, "speedup", None), start_s=getattr(args, "start", None),
                                    end_s=getattr(args, "end", None), quality=getattr(args, "quality", None) or "draft",
                                    overlay=getattr(args, "overlay", True),
                                    spin=getattr(args, "spin", None) or "realtime")
    render.check_settings(settings, cameras, (buf_w, buf_h))  # the one check of each option (twin.render)
    if run_end_s is not None:  # the clip and its frame count (limit) are checked before any simulation
        render.resolve_clip(settings, run_start_s if run_start_s is not None else 0.0, run_end_s)
    return settings


@with_flags
def check_video_args(args: argparse.Namespace, scene_path: str | Path):  # noqa: ANN201 - VideoSettings | None
    """Validate the video options of `twin run` before anything is simulated.

    Checks the model (the forward model is needed), the output path (.mp4, writable folder), fps,
    speedup, start/end (against the cycle's duration when `args.cycle` names one), the camera
    and the frame size against the scene, and that an OpenGL context can be made.

    Returns:
        The validated `twin.render.VideoSettings`, or None when --video was not given.

    Raises:
        TwinInputError: one line naming the bad option and what is allowed.
    """
    if not getattr(args, "video", None):
        return None
    model = getattr(args, "model", "forward")
    if model == "backward":
        raise TwinInputError("--video needs the forward model (MuJoCo trajectory); --model backward has none "
                             "(use --model forward or both)")
    run_start = run_end = None
    cycle_name = getattr(args, "cycle", None)
    if cycle_name:
        from twin.cycles import load_cycle

        cyc = load_cycle(cycle_name)
        run_start, run_end = float(cyc.time_s[0]), float(cyc.time_s[0] + cyc.duration_s)
    settings = video_settings(args, scene_path, run_start, run_end)
    from twin import render

    render.require_gl()
    return settings


def _progress() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def render_run_result(args: argparse.Namespace, result: Any, params: Any, scene_path: str | Path):  # noqa: ANN201
    """Render the forward run `twin run` has just simulated to args.video (no-op without --video).

    Args:
        args: the parsed `twin run` options (with the video options of `add_video_args`).
        result: the forward model's `RunResult` (with its trajectory).
        params: the parameters of the run.
        scene_path: the scene the run used.

    Returns:
        The `twin.render.VideoReport`, or None when --video was not given.

    Raises:
        TwinInputError: bad options, a result without trajectory, no OpenGL context.
    """
    if not getattr(args, "video", None):
        return None
    from twin import render

    record = render.RunRecord.from_result(result, params)
    settings = video_settings(args, scene_path, record.start_s, record.end_s)
    return render_record(args.video, scene_path, params, record, settings)


def render_record(video: str | Path, scene_path: str | Path, params: Any, record: Any, settings: Any):  # noqa: ANN201
    """Render a `twin.render.RunRecord` to `video`. An encoder failure is the system refusing the write
    (ffmpeg: disk full, killed, an I/O error): an OSError, so exit status 1 like every other writer."""
    import errno

    from twin import render

    try:
        return render.render_video(video, scene_path, params, record, settings, progress=_progress())
    except render.EncoderError as exc:
        raise OSError(errno.EIO, f"writing the video failed: {first_line(exc)}", str(video)) from None
