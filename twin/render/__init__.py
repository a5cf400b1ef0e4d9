"""Videos of forward runs: off-screen MuJoCo rendering, data overlays, H.264 MP4.

Modules: `gl` (the OpenGL backend, chosen before mujoco is imported; contexts), `frames` (presets, frame
times, interpolation), `record` (what a video needs from a run), `scene` (cameras, the scene renderer),
`encoder` (ffmpeg), `video` (settings, the rendering pipeline), `overlay` (the data panels).

A forward run records qpos at every control step (`RunResult.extras["trajectory"]`, or
`trajectory.npz` in a results folder). This module replays it: frame j of a video shows cycle time
``t_j = start + j * speedup / fps`` with qpos interpolated linearly between the saved steps; a video of
a clip [start, end) has ``floor((end - start) * fps / speedup)`` frames (the end itself is not a
frame), so it lasts ``(end - start) / speedup`` seconds.

OpenGL. The classic MuJoCo renderer (`mujoco.Renderer`) needs an OpenGL context, and MuJoCo fixes
the backend when `mujoco` is imported (from ``MUJOCO_GL``; PyOpenGL then fixes its platform for the
process). So this module decides *at import*, before it imports mujoco:

* ``MUJOCO_GL`` set by the user: used as it is.
* not set, mujoco not imported yet (Linux): EGL is probed with ctypes (load ``libEGL.so.1``, find a
  device, ``eglInitialize``; ~50 ms, no mujoco involved). If that works, ``MUJOCO_GL=egl``; else, if
  ``libOSMesa`` loads, ``MUJOCO_GL=osmesa``; else, with a display, MuJoCo's own default (GLFW);
  without one ``MUJOCO_GL=disable`` so that ``import mujoco`` (needed for the simulation) cannot fail
  on a half-installed GL stack, and rendering reports what to install.
* not set, but mujoco already imported (it picked GLFW, which needs a display): a warning says so,
  and each renderer is built with the EGL (or OSMesa) context class chosen by the same probes, by
  swapping MuJoCo's `GLContext` during the `mujoco.Renderer` constructor only.

`gl_status()` makes one tiny context and caches the outcome; when no context can be made every
entry point raises one `TwinInputError` line that says what to install or set.

Rendering speed (see docs/RENDER.md). The off-screen framebuffer is shrunk to the frame size (a
1920x1080 buffer costs ~30 % at 640x360 even when only a corner is read back); shadows and
multisampling are the expensive settings under Mesa's llvmpipe. Frames are rendered in the calling
thread and handed to a worker thread, which composes the overlays (`twin.render.overlay`) and pipes the
pixels to ffmpeg (imageio-ffmpeg's bundled binary, libx264, yuv420p, +faststart), itself a separate
process; a ring of `_N_BUFFERS` frame buffers bounds the memory and keeps the three stages busy.
"""

from __future__ import annotations

from twin.render.gl import GL_CHOICE, GLChoice, gl_status, require_gl  # first: chooses MUJOCO_GL  # isort: skip
from twin.render.encoder import EncoderError, _FFmpeg  # noqa: F401 - _FFmpeg for the tests
from twin.render.frames import (DEFAULT_CAMERA, DEFAULT_FPS, DEFAULT_SIZE, FREE_CAMERAS, MAX_AUTO_VIDEO_S,
                                QUALITY_PRESETS, QualityPreset, auto_speedup, frame_count, frame_times_s,
                                interpolate_qpos)
from twin.render.record import RunRecord
from twin.render.scene import SceneRenderer, camera_names, check_frame_size, check_size, display_qpos
from twin.render.video import (VideoReport, VideoSettings, _overlay_for, _pipeline,  # noqa: F401 - tests
                               check_settings, check_video_path, render_still, render_video, resolve_clip)

__all__ = [
    "DEFAULT_CAMERA",
    "DEFAULT_FPS",
    "DEFAULT_SIZE",
    "EncoderError",
    "FREE_CAMERAS",
    "GL_CHOICE",
    "MAX_AUTO_VIDEO_S",
    "QUALITY_PRESETS",
    "GLChoice",
    "QualityPreset",
    "RunRecord",
    "SceneRenderer",
    "VideoReport",
    "VideoSettings",
    "auto_speedup",
    "camera_names",
    "check_frame_size",
    "check_settings",
    "check_size",
    "check_video_path",
    "display_qpos",
    "frame_count",
    "frame_times_s",
    "gl_status",
    "interpolate_qpos",
    "render_still",
    "render_video",
    "resolve_clip",
    "require_gl",
]
