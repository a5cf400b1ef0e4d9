from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
import numpy as np

from twin.errors import TwinInputError, param
from twin.limits import MAX_VIDEO_FRAMES
from twin.render.encoder import _ENCODE_NS_PER_PX, _FFmpeg
from twin.render.frames import DEFAULT_CAMERA, DEFAULT_FPS, DEFAULT_SIZE, QUALITY_PRESETS, QualityPreset, _N_BUFFERS, _SWITCH_INTERVAL_S, auto_speedup, frame_count, frame_times_s, interpolate_qpos
from twin.render.gl import GL_CHOICE, require_gl
from twin.render.record import RunRecord
from twin.render.scene import SceneRenderer, _check_camera, camera_names, check_frame_size, check_size, check_spin, display_qpos


# ------------------------------------------------------------------------------------------------
# the video


@dataclass(frozen=True)
class VideoSettings:
    """What to render.

    Attributes:
        camera: a named camera of the scene, or "orbit" / "track".
        width, height: frame size [px], even, within the scene's off-screen buffer.
        fps: frames per second of the video.
        speedup: seconds of cycle per second of video; None = `auto_speedup` of the clip.
        start_s, end_s: the clip [start, end) in cycle time; None = the whole run.
        quality: "draft" or "final" (`QUALITY_PRESETS`).
        overlay: composite the data panels (frames smaller than `twin.render.overlay.MIN_OVERLAY_SIZE`
            never get them).
        spin: "realtime": in a time-lapse (speedup > 1) the hinge angles (wheels, rollers, shafts)
            are shown divided by the speedup, so they turn at their real speed instead of aliasing
            into flicker; "cycle": the true angles at each frame's cycle time (always the case
            for speedup <= 1, i.e. real time and slow motion).
    """

    camera: str = DEFAULT_CAMERA
    width: int = DEFAULT_SIZE[0]
    height: int = DEFAULT_SIZE[1]
    fps: float = DEFAULT_FPS
    speedup: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    quality: str = "draft"
    overlay: bool = True
    spin: str = "realtime"


@dataclass(frozen=True)
class VideoReport:
    """What `render_video` produced."""

    path: str
    n_frames: int
    fps: float
    speedup: float
    start_s: float
    end_s: float
    width: int
    height: int
    camera: str
    quality: str
    overlay: bool
    estimate_s: float
    wall_s: float
    size_bytes: int

    @property
    def video_s(self) -> float:
        """Length of the video [s]."""
        return self.n_frames / self.fps

    @property
    def fps_rendered(self) -> float:
        """Frames per second of wall time, end to end."""
        return self.n_frames / self.wall_s if self.wall_s > 0 else float("nan")


def check_settings(settings: VideoSettings, cameras: list[str] | None = None,
                   buffer_size: tuple[int, int] | None = None) -> None:
    """The one check of every video setting on its own (the run's span is `resolve_clip`'s).

    Args:
        settings: what to render.
        cameras: the scene's camera names (with the free ones); None = not checked here (the scene
            checks its camera when the renderer is made).
        buffer_size: the scene's off-screen buffer (width, height); None = not checked here.

    Raises:
        TwinInputError: fps or speedup not a positive number, start or end not finite, start >= end, an
            unknown quality, spin mode or camera, a frame size that is odd, too small or too large.
    """
    if not (math.isfinite(settings.fps) and settings.fps > 0):
        raise TwinInputError(f"{param('fps')} must be a positive number, got {settings.fps:g}")
    if settings.speedup is not None and not (math.isfinite(settings.speedup) and settings.speedup > 0):
        raise TwinInputError(f"{param('speedup')} must be a positive number (or auto), got {settings.speedup:g}")
    for name, value in (("start_s", settings.start_s), ("end_s", settings.end_s)):
        if value is not None and not math.isfinite(value):
            raise TwinInputError(f"{param(name)} must be a finite number of seconds, got {value:g}")
    if settings.start_s is not None and settings.end_s is not None and settings.start_s >= settings.end_s:
        raise TwinInputError(f"{param('start_s')} {settings.start_s:g} s must be before {param('end_s')} "
                             f"{settings.end_s:g} s")
    if settings.quality not in QUALITY_PRESETS:
        raise TwinInputError(f"{param('quality')} must be one of {', '.join(QUALITY_PRESETS)}, got {settings.quality!r}")
    check_spin(settings.spin)
    if cameras is not None:
        _check_camera(settings.camera, cameras)
    if buffer_size is not None:
        check_frame_size(settings.width, settings.height, *buffer_size)


def check_video_path(path: str | os.PathLike[str]) -> None:
    """An H.264 video goes into an .mp4 file."""
    if os.path.splitext(os.fspath(path))[1].lower() != ".mp4":
        raise TwinInputError(f"{param('video_path')} '{os.fspath(path)}' must end in .mp4 (the video is H.264 in an "
                             "MP4 file)")


def resolve_clip(settings: VideoSettings, run_start_s: float, run_end_s: float) -> tuple[float, float, float]:
    """(start, end, speedup) of the clip, checked against the run (the settings themselves: `check_settings`).

    Raises:
        TwinInputError: start >= end, a bound outside the run, too many frames, or a clip shorter than one
            frame.
    """
    start = run_start_s if settings.start_s is None else float(settings.start_s)
    end = run_end_s if settings.end_s is None else float(settings.end_s)
    if start >= end:
        raise TwinInputError(f"{param('start_s')} {start:g} s must be before {param('end_s')} {end:g} s")
    tol = 1e-6 * max(1.0, abs(run_end_s))
    if start < run_start_s - tol or start >= run_end_s:
        raise TwinInputError(f"{param('start_s')} {start:g} s is outside the run ({run_start_s:g} .. {run_end_s:g} s)")
    if end > run_end_s + tol:
        raise TwinInputError(f"{param('end_s')} {end:g} s is past the end of the run ({run_end_s:g} s)")
    end = min(end, run_end_s)
    speedup = auto_speedup(end - start) if settings.speedup is None else float(settings.speedup)
    n_float = (end - start) * settings.fps / speedup  # a float first: fps 1e300 must not overflow int()
    if not n_float <= MAX_VIDEO_FRAMES:
        raise TwinInputError(f"the clip {start:g} .. {end:g} s makes {n_float:.3g} frames at {param('fps')} "
                             f"{settings.fps:g} and {param('speedup')} {speedup:g}, more than the limit of "
                             f"{MAX_VIDEO_FRAMES}")
    if frame_count(start, end, settings.fps, speedup) < 1:
        raise TwinInputError(f"the clip {start:g} .. {end:g} s is shorter than one frame at {param('fps')} "
                             f"{settings.fps:g} and {param('speedup')} {speedup:g}")
    return start, end, speedup


def _overlay_for(record: RunRecord, params, width: int, height: int, times: np.ndarray):  # noqa: ANN001, ANN202
    """The run's `twin.render.overlay.Overlay` for these frames, or None (see `_no_overlay_reason`)."""
    from twin.render.overlay import Overlay, OverlaySignals

    if _no_overlay_reason(record, width, height):
        return None
    log = record.log
    components = None
    if params is not None:
        from twin.components import build_components

        components = build_components(params)
    parts = [record.vehicle.upper().replace("_", "-"), record.cycle.upper()]
    if record.final_ratio is not None:
        parts.append(f"final drive {float(record.final_ratio):g}")
    parts.append("forward model")
    sig = OverlaySignals(time_s=log["time_s"], speed_ref_mps=log["speed_ref_mps"], speed_mps=log["speed_mps"],
                         gear=log["gear"], motor_speed_rad_s=log["motor_speed_rad_s"],
                         motor_torque_nm=log["motor_torque_nm"], battery_soc=log["battery_soc"],
                         battery_power_w=log["battery_internal_power_w"], phase=record.phase_labels(),
                         title=" · ".join(p for p in parts if p))
    return Overlay(width, height, sig, times, components)


def _no_overlay_reason(record: RunRecord, width: int, height: int) -> str:
    """Why a video of this run at this size gets no overlays ("" when it does)."""
    from twin.render.overlay import MIN_OVERLAY_SIZE

    if width < MIN_OVERLAY_SIZE[0] or height < MIN_OVERLAY_SIZE[1]:
        return f"no overlays below {MIN_OVERLAY_SIZE[0]}x{MIN_OVERLAY_SIZE[1]}"
    missing = [k for k in RunRecord.LOG_KEYS if k not in record.log]
    if missing:
        return f"no overlays (the run did not log {', '.join(missing)})"
    return ""


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def render_video(path: str | os.PathLike[str], scene_path: str | os.PathLike[str], params, record: RunRecord,
                 settings: VideoSettings = VideoSettings(), *, progress: bool = True,
                 log=_say) -> VideoReport:  # noqa: ANN001, B008
    """Render a saved forward run to an H.264 MP4.

    Args:
        path: the .mp4 to write (written to a temporary file in the same folder, then renamed).
        scene_path: the scene the run used.
        params: the run's parameters (`VehicleParams`; compiles the scene, and the efficiency map).
        record: the run's trajectory and logged signals.
        settings: what to render.
        progress: show a tqdm progress bar on stderr.
        log: called with one line before rendering (frames, estimate) and one after; None = silent.

    Returns:
        What was written, with timings.

    Raises:
        TwinInputError: bad settings, an unknown camera, a size larger than the scene's off-screen
            buffer, an unwritable path, no OpenGL context.
    """
    import time

    from twin.io import atomic_write, check_writable_file
    from twin.forward.sim import build_model

    out = check_writable_file(path, force=True)
    check_video_path(out)
    check_settings(settings)
    start, end, speedup = resolve_clip(settings, record.start_s, record.end_s)
    model, _ = build_model(scene_path, params)
    if model.nq != record.qpos.shape[1]:
        raise TwinInputError(f"the trajectory has {record.qpos.shape[1]} positions per state, scene "
                             f"'{scene_path}' has nq = {model.nq}: render it with the scene of the run ({param('scene')})")
    _check_camera(settings.camera, camera_names(model))
    check_size(model, settings.width, settings.height)
    require_gl()
    times = frame_times_s(start, end, settings.fps, speedup)
    n = times.size
    qpos = interpolate_qpos(record.traj_time_s, record.qpos, times)
    qpos = display_qpos(model, qpos, speedup, settings.spin)
    w, h = settings.width, settings.height
    overlay = _overlay_for(record, params, w, h, times) if settings.overlay else None
    preset = QUALITY_PRESETS[settings.quality]
    t_wall = time.perf_counter()
    with SceneRenderer(model, settings.camera, w, h, preset) as sr:
        estimate = _estimate_s(sr, overlay, qpos, times, settings.fps, n)
        if log is not None:
            log(f"video: {n} frames = {n / settings.fps:.1f} s at {settings.fps:g} fps, cycle {start:g}-{end:g} s at "
                f"{speedup:g}x, {w}x{h} {settings.quality}, camera {settings.camera}"
                f"{', ' + _no_overlay_reason(record, w, h) if overlay is None and settings.overlay else ''}: "
                f"estimated {_mmss(estimate)} ({GL_CHOICE.backend})")

        def write(tmp: str) -> None:
            _pipeline(sr, overlay, qpos, settings.fps, tmp, preset, progress)

        atomic_write(out, write)
    wall = time.perf_counter() - t_wall
    report = VideoReport(path=str(out), n_frames=n, fps=settings.fps, speedup=speedup, start_s=start, end_s=end,
                         width=w, height=h, camera=settings.camera, quality=settings.quality,
                         overlay=overlay is not None, estimate_s=estimate, wall_s=wall,
                         size_bytes=out.stat().st_size)
    if log is not None:
        log(f"video written to {out} ({report.video_s:.1f} s, {report.size_bytes / 1e6:.1f} MB) in {_mmss(wall)}, "
            f"{report.fps_rendered:.1f} frames/s")
    return report


def render_still(path: str | os.PathLike[str] | None, scene_path: str | os.PathLike[str], params, record: RunRecord,
                 t_s: float, settings: VideoSettings = VideoSettings()) -> np.ndarray:  # noqa: ANN001, B008
    """Render the frame of cycle time t_s, with overlays, as a PNG (e.g. for a README).

    The orbit camera stands where the whole-run video (from the run's start at the settings'
    speedup) has it at that moment; the overlays' scrolling window ends at t_s + `SPEED_FUTURE_S`.

    Args:
        path: the .png to write, or None to only return the image.
        scene_path, params, record: as for `render_video`.
        t_s: cycle time to show [s], within the run.
        settings: camera, size, quality, overlay, spin (fps/start/end are not used; speedup sets
            the orbit position and the spin scaling).

    Returns:
        The image (height x width x 3 uint8).

    Raises:
        TwinInputError: as for `render_video`, or t_s outside the run.
    """
    from twin.io import atomic_write
    from twin.forward.sim import build_model

    if not record.start_s <= t_s <= record.end_s:
        raise TwinInputError(f"t = {t_s:g} s is outside the run ({record.start_s:g} .. {record.end_s:g} s)")
    speedup = settings.speedup or auto_speedup(record.end_s - record.start_s)
    model, _ = build_model(scene_path, params)
    check_size(model, settings.width, settings.height)
    require_gl()
    times = np.array([float(t_s)])
    qpos = interpolate_qpos(record.traj_time_s, record.qpos, times)
    qpos = display_qpos(model, qpos, speedup, settings.spin)
    overlay = _overlay_for(record, params, settings.width, settings.height, times) if settings.overlay else None
    with SceneRenderer(model, settings.camera, settings.width, settings.height, settings.quality) as sr:
        img = sr.render(qpos[0], (t_s - record.start_s) / speedup)
    if overlay is not None:
        overlay.compose(img, 0)
    if path is not None:
        import imageio.v3 as iio

        atomic_write(path, lambda tmp: iio.imwrite(tmp, img, extension=".png", optimize=True))
    return img


def _mmss(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}:{s % 60:02d}"


def _estimate_s(sr: SceneRenderer, overlay, qpos: np.ndarray, times: np.ndarray, fps: float,  # noqa: ANN001
                n: int) -> float:
    """Seconds for the whole video, from timing a few frames spread over the clip.

    Per frame: the render time, plus half of the overlay and encoder time (they run beside the
    renderer, but on two cores they take part of llvmpipe's CPU; the ratio was measured, see
    docs/RENDER.md). The overlay of each sample frame is composed twice and the second one timed,
    so the one-off rendering of a speed-strip chunk is not counted as per-frame cost.
    """
    import time

    buf = np.empty((sr.height, sr.width, 3), dtype=np.uint8)
    picks = np.unique(np.linspace(0, n - 1, min(n, 5)).astype(int))
    sr.render(qpos[picks[0]], 0.0, out=buf)  # warm-up (first upload of the scene)
    t_r = t_o = 0.0
    for j in picks:
        a = time.perf_counter()
        sr.render(qpos[j], j / fps, out=buf)
        t_r += time.perf_counter() - a
        if overlay is not None:
            overlay.compose(buf, int(j))
            a = time.perf_counter()
            overlay.compose(buf, int(j))
            t_o += time.perf_counter() - a
    k = len(picks)
    encode_s = _ENCODE_NS_PER_PX.get(sr.preset.x264_preset, 12.0) * 1e-9 * sr.width * sr.height
    return n * (t_r / k + 0.5 * (t_o / k + encode_s))


def _pipeline(sr: SceneRenderer, overlay, qpos: np.ndarray, fps: float, path: str,  # noqa: ANN001
              preset: QualityPreset, progress: bool) -> None:
    """Render every frame here; compose the overlays and encode in a worker thread."""
    import queue
    import threading

    from twin.progress import progress_bar

    n = qpos.shape[0]
    free: queue.Queue = queue.Queue()
    for _ in range(_N_BUFFERS):
        free.put(np.empty((sr.height, sr.width, 3), dtype=np.uint8))
    full: queue.Queue = queue.Queue()
    errors: list[BaseException] = []
    enc = _FFmpeg(path, sr.width, sr.height, fps, preset)

    def work() -> None:
        try:
            while True:
                item = full.get()
                if item is None:
                    break
                j, buf = item
                if overlay is not None:
                    overlay.compose(buf, j)
                enc.write(buf)
                free.put(buf)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            errors.append(exc)
            free.put(None)  # wake the renderer

    worker = threading.Thread(target=work, name="twin-video-encode", daemon=True)
    # The renderer releases the GIL inside mjr_render; when it returns it must not wait up to the
    # default 5 ms switch interval for the worker's Python code to yield (measured: +5..10 % fps).
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, _SWITCH_INTERVAL_S))
    worker.start()
    bar = progress_bar(total=n, unit="frame", desc="video", disable=not progress, dynamic_ncols=True)
    ok = False
    try:
        for j in range(n):
            buf = free.get()
            if buf is None or errors:
                break
            sr.render(qpos[j], j / fps, out=buf)
            full.put((j, buf))
            bar.update(1)
        full.put(None)
        worker.join()
        if errors:
            raise errors[0]
        enc.close()
        ok = True
    finally:
        bar.close()
        if not ok:
            full.put(None)
            enc.kill()
            worker.join(timeout=5)
        sys.setswitchinterval(switch)
