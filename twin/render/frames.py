from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np




DEFAULT_CAMERA = "orbit"
DEFAULT_SIZE = (1280, 720)
DEFAULT_FPS = 30.0
MAX_AUTO_VIDEO_S = 120.0
"""`auto_speedup` keeps a video at most this long."""

FREE_CAMERAS = ("orbit", "track")
"""Camera names that are not in the scene: a free camera orbiting the van, and one tracking the chassis."""

ORBIT_PERIOD_S = 60.0
"""Seconds of video per revolution of the orbit camera."""

_NICE_SPEEDUPS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 80, 100, 120, 150, 200, 300, 400, 600)
_N_BUFFERS = 4
_SWITCH_INTERVAL_S = 0.001
_INSTALL_HINT = ("install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6 "
                 "and set MUJOCO_GL=osmesa)")


MIN_PEAK_KBPS = 400
"""The smallest peak rate a preset's cap scales down to [kbit/s]: below it small, slow clips (640x360 at
10 fps would get 62 kbit/s) turn to blocks."""


@dataclass(frozen=True)
class QualityPreset:
    """Renderer settings of a quality preset.

    Attributes:
        name: "draft" or "final".
        offsamples: multisample anti-aliasing samples of the off-screen buffer (0 = none).
        shadows: render the shadows of the lights that cast them.
        shadowsize_px: side of the shadow map.
        reflections: render reflective surfaces.
        crf: libx264 constant rate factor (lower = better, larger file).
        x264_preset: libx264 speed preset.
        max_kbps_720p30: the encoder's peak bit rate at 1280x720 and 30 fps (x264's VBV, `-maxrate`,
            over a 2-s buffer), scaled with pixels per second for other sizes and frame rates; None: the
            CRF alone decides (`max_kbps`).
    """

    name: str
    offsamples: int
    shadows: bool
    shadowsize_px: int
    reflections: bool
    crf: int
    x264_preset: str
    max_kbps_720p30: int | None = None

    def max_kbps(self, width: int, height: int, fps: float) -> int | None:
        """The peak bit rate for this frame size and rate [kbit/s] (None: uncapped)."""
        if self.max_kbps_720p30 is None:
            return None
        return max(MIN_PEAK_KBPS, int(round(self.max_kbps_720p30 * width * height * fps / (1280 * 720 * 30.0))))


QUALITY_PRESETS: dict[str, QualityPreset] = {
    # Measured with llvmpipe on the 2-core machine (docs/RENDER.md), bare renderer, orbit camera:
    # draft ~75-95 fps at 640x360 and ~45 at 1280x720; final ~13 / ~8. Shadows and 2x MSAA each
    # cost ~1.6x and the costs multiply (~3x together). Draft encodes with x264 "ultrafast": on two
    # cores the encoder takes its CPU from llvmpipe; "veryfast" cost ~15 % of the draft frame rate
    # at 1280x720 but makes files ~3x smaller. Final is render-bound, so it uses "veryfast".
    # Draft's peak rate keeps a 2-minute 720p30 video under 15 MB: 750 kbit/s x 120 s = 11.3 MB, plus the
    # MP4's few kB (docs/RENDER.md, "File size"); uncapped, "ultrafast" at CRF 23 wrote 51 MB for the NEDC.
    "draft": QualityPreset("draft", offsamples=0, shadows=False, shadowsize_px=1024, reflections=False, crf=23,
                           x264_preset="ultrafast", max_kbps_720p30=750),
    "final": QualityPreset("final", offsamples=2, shadows=True, shadowsize_px=2048, reflections=False, crf=21,
                           x264_preset="veryfast"),
}


# ------------------------------------------------------------------------------------------------
# frames and time


def frame_count(start_s: float, end_s: float, fps: float, speedup: float) -> int:
    """Number of frames of the clip [start_s, end_s): floor((end - start) * fps / speedup).

    A tolerance of 1e-9 frames keeps exact multiples from losing their last frame to rounding.
    """
    return int(math.floor((end_s - start_s) * fps / speedup + 1e-9))


def frame_times_s(start_s: float, end_s: float, fps: float, speedup: float) -> np.ndarray:
    """Cycle time of every frame: start + j * speedup / fps for j = 0 .. frame_count - 1."""
    return start_s + np.arange(frame_count(start_s, end_s, fps, speedup)) * (speedup / fps)


def auto_speedup(duration_s: float, max_video_s: float = MAX_AUTO_VIDEO_S) -> float:
    """The smallest "nice" time-lapse factor (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, ...) that keeps the
    video of `duration_s` seconds of cycle at most `max_video_s` long (NEDC 1180 s -> 10, WLTC 1800 s -> 15)."""
    need = duration_s / max_video_s
    for k in _NICE_SPEEDUPS:
        if k >= need - 1e-9:
            return float(k)
    return float(math.ceil(need))


def interpolate_qpos(time_s: np.ndarray, qpos: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """qpos at the times t_s, linear between the saved steps (clamped to the first/last step).

    Args:
        time_s: (n,) increasing times of the saved states.
        qpos: (n, nq) saved positions (any float dtype).
        t_s: (m,) times wanted.

    Returns:
        (m, nq) float64 positions.
    """
    tt = np.asarray(time_s, dtype=float)
    q = np.asarray(qpos, dtype=float)
    t = np.clip(np.asarray(t_s, dtype=float), tt[0], tt[-1])
    if tt.size == 1:
        return np.repeat(q[:1], t.size, axis=0)
    i = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2)
    w = ((t - tt[i]) / (tt[i + 1] - tt[i]))[:, None]
    return q[i] * (1.0 - w) + q[i + 1] * w
