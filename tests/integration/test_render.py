"""Videos of forward runs: frame count, picture, spinning rollers, H.264/yuv420p file, `twin render` of a
saved run, the OpenGL choice, and one clear error line for each bad option.

Frame convention under test: a clip [start, end) at `fps` and `speedup` has
floor((end - start) * fps / speedup) frames, frame j at cycle time start + j * speedup / fps.

Tests that draw need an OpenGL context (EGL or OSMesa); the module probes once and skips those with
the probe's reason when none can be made. The bad-input tests fail before any context is needed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import render  # first: chooses MUJOCO_GL before mujoco is imported
from twin.cli import render as cli_render
from twin.cli import video as cli_video
from twin.cycles import Cycle
from twin.errors import TwinInputError

ROOT = Path(__file__).resolve().parents[2]
DYNO = ROOT / "scenes" / "dyno.xml"

GL_OK, GL_MESSAGE = render.gl_status()
needs_gl = pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_MESSAGE}")
pytestmark = pytest.mark.render


def _parser() -> argparse.ArgumentParser:
    """`twin`-like parser: a `run`-like command with the video options, and `render`."""
    from twin.cli.common import TwinParser

    parser = TwinParser(prog="twin")
    sub = parser.add_subparsers(dest="command", parser_class=TwinParser)
    run = sub.add_parser("run")
    run.add_argument("scene")
    run.add_argument("--cycle")
    run.add_argument("--model", default="forward")
    cli_video.add_video_args(run)
    cli_render.register(sub)
    return parser


def _args(*argv: str) -> argparse.Namespace:
    return _parser().parse_args(list(argv))


@pytest.fixture(scope="module")
def run(tmp_path_factory, van_params):  # noqa: ANN001, ANN201
    """A 20 s forward run (0 -> 40 km/h -> 0) and its results folder."""
    from twin.io import write_run_dir
    from twin.forward import run_forward

    t = np.array([0.0, 2.0, 9.0, 14.0, 19.0, 20.0])
    v = np.array([0.0, 0.0, 40.0, 40.0, 0.0, 0.0]) / 3.6
    result = run_forward(van_params, Cycle("ramp", t, v), DYNO)
    folder = tmp_path_factory.mktemp("run")
    write_run_dir(folder, [result], van_params)
    return result, folder


def _read_video(path: Path) -> tuple[dict, np.ndarray]:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = np.stack([np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in gen])
    return meta, frames


def _roller_mask(params, camera: str, width: int, height: int) -> np.ndarray:  # noqa: ANN001
    """Pixels of the roller geoms in the camera's view (segmentation render)."""
    import mujoco

    from twin.forward.sim import build_model

    model, _ = build_model(DYNO, params)
    rollers = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("roller_rl", "roller_rr")}
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in rollers]
    with render.SceneRenderer(model, camera, width, height, "draft") as sr:
        sr.renderer.enable_segmentation_rendering()
        seg = sr.render(model.qpos0)
    return (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(seg[..., 0], geoms)


# ------------------------------------------------------------------------------------------------ frames


def test_frame_convention() -> None:
    assert render.frame_count(0.0, 10.0, 30.0, 10.0) == 30
    assert render.frame_count(2.0, 6.0, 10.0, 1.0) == 40
    assert render.frame_count(0.0, 1180.0, 30.0, 10.0) == 3540
    assert render.frame_count(0.0, 1.0, 3.0, 0.7) == 4  # floor(4.29)
    t = render.frame_times_s(5.0, 7.0, 10.0, 2.0)
    assert t.size == 10 and t[0] == 5.0 and np.allclose(np.diff(t), 0.2)
    assert render.auto_speedup(20.0) == 1.0
    assert render.auto_speedup(1180.0) == 10.0
    assert render.auto_speedup(1800.0) == 15.0


def test_interpolate_qpos_is_linear() -> None:
    time_s = np.array([0.0, 1.0, 2.0])
    qpos = np.array([[0.0, 10.0], [1.0, 30.0], [3.0, 30.0]], dtype=np.float32)
    q = render.interpolate_qpos(time_s, qpos, np.array([0.0, 0.25, 1.5, 2.0, 5.0]))
    assert np.allclose(q, [[0, 10], [0.25, 15], [2, 30], [3, 30], [3, 30]])


def test_time_lapse_spin_is_scaled_to_real_speed(van_params) -> None:  # noqa: ANN001
    import mujoco

    from twin.forward.sim import build_model

    model, _ = build_model(DYNO, van_params)
    q = np.tile(np.asarray(model.qpos0, dtype=float), (2, 1))
    q[1] += 50.0
    hinge = model.jnt_qposadr[model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE]
    slide = model.jnt_qposadr[model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE]
    shown = render.display_qpos(model, q, 10.0, "realtime")
    assert np.allclose(shown[1, hinge] - shown[0, hinge], 5.0)
    assert np.allclose(shown[1, slide] - shown[0, slide], 50.0)
    assert render.display_qpos(model, q, 10.0, "cycle") is q
    assert render.display_qpos(model, q, 0.5, "realtime") is q  # slow motion: true angles


# ------------------------------------------------------------------------------------------------ videos


@needs_gl
def test_clip_frames_picture_rollers_and_codec(run, van_params, tmp_path) -> None:  # noqa: ANN001
    result, _ = run
    out = tmp_path / "clip.mp4"
    args = _args("run", str(DYNO), "--video", str(out), "--camera", "wheel_closeup", "--size", "320x180",
                 "--fps", "10", "--speedup", "1", "--start", "4", "--end", "8", "--quality", "draft")
    assert cli_video.check_video_args(args, DYNO) is not None
    report = cli_video.render_run_result(args, result, van_params, DYNO)
    assert report.n_frames == 40 == render.frame_count(4.0, 8.0, 10.0, 1.0)
    assert not report.overlay  # 320x180 is below twin.render.overlay.MIN_OVERLAY_SIZE

    meta, frames = _read_video(out)
    assert "h264" in meta["codec"] and meta["pix_fmt"].startswith("yuv420p"), meta
    assert tuple(meta["size"]) == (320, 180)
    assert frames.shape[0] == 40
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 40
    assert float(frames.std()) > 20.0  # not blank
    assert min(float(f.std()) for f in frames) > 10.0

    # the rollers turn (4..8 s: 14 -> 40 km/h): their pixels change between frames, the floor does not
    mask = _roller_mask(van_params, "wheel_closeup", 320, 180)
    assert mask.sum() > 500
    diffs = np.abs(frames[1:].astype(int) - frames[:-1].astype(int)).mean(axis=3)
    roller_change = diffs[:, mask].mean()
    still = np.zeros_like(mask)
    still[:40, 200:] = True  # top right: the van body and the floor, which stand still
    still &= ~mask
    assert roller_change > 8.0, roller_change
    assert roller_change > 4.0 * diffs[:, still].mean()


@needs_gl
def test_twin_render_of_a_saved_run_gives_the_same_frames(run, tmp_path) -> None:  # noqa: ANN001
    _, folder = run
    out = tmp_path / "again.mp4"
    args = _args("render", str(folder), "--video", str(out), "--camera", "wheel_closeup", "--size", "320x180",
                 "--fps", "10", "--speedup", "1", "--start", "4", "--end", "8", "--quality", "draft")
    assert args.func(args) == 0
    meta, frames = _read_video(out)
    assert frames.shape[0] == 40
    assert "h264" in meta["codec"]
    # default output name and the whole run at auto speedup (20 s of cycle -> 1x, 10 fps -> 200 frames)
    args = _args("render", str(folder), "--size", "160x90", "--fps", "10", "--quality", "draft", "--camera", "top")
    assert args.func(args) == 0
    import imageio_ffmpeg

    assert imageio_ffmpeg.count_frames_and_secs(str(folder / "video.mp4"))[0] == 200


@needs_gl
def test_overlays_are_drawn(run, van_params, tmp_path) -> None:  # noqa: ANN001
    result, _ = run
    record = render.RunRecord.from_result(result, van_params)
    common = dict(camera="side", width=640, height=360, fps=10.0, speedup=2.0, start_s=8.0, end_s=10.0,
                  quality="draft")
    with_ov = render.render_video(tmp_path / "a.mp4", DYNO, van_params, record, render.VideoSettings(**common),
                                  progress=False, log=None)
    without = render.render_video(tmp_path / "b.mp4", DYNO, van_params, record,
                                  render.VideoSettings(**common, overlay=False), progress=False, log=None)
    assert with_ov.overlay and not without.overlay and with_ov.n_frames == without.n_frames == 10
    _, fa = _read_video(tmp_path / "a.mp4")
    _, fb = _read_video(tmp_path / "b.mp4")
    diff = np.abs(fa.astype(int) - fb.astype(int)).mean(axis=(0, 3))
    assert diff[:60, :120].mean() > 20.0  # the state panel, top left
    assert diff[150:230, 250:400].mean() < 3.0  # the van in the middle is left alone


@needs_gl
def test_gl_backend_is_chosen_before_mujoco_and_late_import_still_renders() -> None:
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("import twin.render as r; print(r.GL_CHOICE.how, r.GL_CHOICE.backend); ok, _ = r.gl_status(); print(ok)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         check=True).stdout.split()
    assert out[0] == "auto" and out[-1] == "True", out
    late = "import warnings, mujoco\nwarnings.simplefilter('ignore')\n" + code
    out = subprocess.run([sys.executable, "-c", late], env=env, capture_output=True, text=True, timeout=120,
                         check=True).stdout.split()
    assert out[0] == "late" and out[-1] == "True", out


# ------------------------------------------------------------------------------------------------ bad input


def _error(*argv: str, scene: Path = DYNO) -> str:
    from twin.io import release_outputs

    with pytest.raises(TwinInputError) as info:
        args = _args(*argv)
        try:
            if args.command == "render":
                args.func(args)
            else:
                cli_video.check_video_args(args, scene)
        finally:
            release_outputs()  # as `twin.cli.main` does on every exit
    message = str(info.value)
    assert "\n" not in message
    return message


def test_bad_video_options_give_one_line(tmp_path, run) -> None:  # noqa: ANN001
    ok = str(tmp_path / "v.mp4")
    msg = _error("run", str(DYNO), "--video", ok, "--camera", "dashcam")
    assert "dashcam" in msg and "wheel_closeup" in msg and "orbit" in msg and "track" in msg
    msg = _error("run", str(DYNO), "--video", ok, "--size", "3840x2160")
    assert "1920x1080" in msg and "off-screen buffer" in msg
    assert "even" in _error("run", str(DYNO), "--video", ok, "--size", "641x360")
    assert "WIDTHxHEIGHT" in _error("run", str(DYNO), "--video", ok, "--size", "big")
    # the path itself is claimed by the command (twin.io.claim_output, the rule of every output): a missing
    # parent folder is created, a folder or an existing file (without --force) is refused
    from twin.io import claim_output

    claim_output(tmp_path / "no" / "such" / "v.mp4", flag="--video", folder=False).release()
    assert (tmp_path / "no" / "such").is_dir()
    with pytest.raises(TwinInputError, match="is a folder"):
        claim_output(tmp_path, flag="--video", folder=False)
    assert ".mp4" in _error("run", str(DYNO), "--video", str(tmp_path / "v.avi"))
    assert "--fps" in _error("run", str(DYNO), "--video", ok, "--fps", "0")
    assert "--fps" in _error("run", str(DYNO), "--video", ok, "--fps", "-5")
    assert "--fps" in _error("run", str(DYNO), "--video", ok, "--fps", "ten")
    assert "--speedup" in _error("run", str(DYNO), "--video", ok, "--speedup", "0")
    assert "--speedup" in _error("run", str(DYNO), "--video", ok, "--speedup", "-2")
    assert "before --end" in _error("run", str(DYNO), "--video", ok, "--start", "50", "--end", "20")
    assert "before --end" in _error("run", str(DYNO), "--video", ok, "--start", "20", "--end", "20")
    assert "past the end" in _error("run", str(DYNO), "--cycle", "nedc", "--video", ok, "--end", "5000")
    assert "forward model" in _error("run", str(DYNO), "--model", "backward", "--video", ok)
    # twin render
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no trajectory.npz" in _error("render", str(empty), "--video", ok)
    assert "does not exist" in _error("render", str(tmp_path / "missing"), "--video", ok)
    _, folder = run
    assert "past the end" in _error("render", str(folder), "--video", ok, "--end", "25")
    assert "dashcam" in _error("render", str(folder), "--video", ok, "--camera", "dashcam")


def test_no_video_means_nothing_to_do(run, van_params) -> None:  # noqa: ANN001
    result, _ = run
    args = _args("run", str(DYNO))
    assert cli_video.check_video_args(args, DYNO) is None
    assert cli_video.render_run_result(args, result, van_params, DYNO) is None


def test_cli_main_exit_code(tmp_path) -> None:  # noqa: ANN001
    """Through `twin.cli.main`: `render` is a command of the parser; a folder without a run exits with 2."""
    from twin import cli

    parser = cli.build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]  # noqa: SLF001
    assert subs and "render" in subs[0].choices
    assert cli.main(["render", str(tmp_path), "--video", str(tmp_path / "v.mp4")]) == 2


def test_video_into_the_new_out_folder(tmp_path):
    """`--out DIR --video DIR/run.mp4` works although DIR does not exist before the run."""
    out = tmp_path / "new_run"
    args = argparse.Namespace(video=str(out / "run.mp4"), out=str(out), model="forward", cycle=None, camera="side",
                              size=(320, 180), fps=10.0, speedup=None, start=None, end=None, quality="draft",
                              overlay=True, spin="realtime")
    try:
        cli_video.check_video_args(args, str(ROOT / "scenes" / "dyno.xml"))
    except Exception as exc:  # a missing GL context is the only acceptable failure here
        assert "OpenGL" in str(exc) or "GL" in str(exc), exc
    assert not out.exists()


def test_an_encoder_failure_is_a_refused_write_exit_1(run, tmp_path, monkeypatch, capsys) -> None:  # noqa: ANN001
    """ffmpeg failing under the video (a full disk, say) is the system refusing the write: one line naming the
    file, exit status 1 like every other writer (it was 2, a bad input), and no video left."""
    from twin import cli

    def full_disk(video, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        raise render.EncoderError("ffmpeg failed (exit 1): No space left on device")

    monkeypatch.setattr(render, "render_video", full_disk)
    video = tmp_path / "v.mp4"
    code = cli.main(["render", str(run[1]), "--video", str(video), "--quality", "draft"])
    _, err = capsys.readouterr()
    assert code == 1, err
    assert err.count("\n") == 1 and "No space left on device" in err and str(video) in err, err
    assert not video.exists()
