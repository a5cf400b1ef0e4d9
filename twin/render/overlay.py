"""Data overlays for the run videos: drawn once with matplotlib, then updated per frame with numpy.

Every frame of a video gets three panels composited over the 3D view:

* top left, the state: cycle time and phase, speed (actual and reference), engaged gear, state of
  charge and battery power (with bar gauges), motor speed, torque and efficiency;
* bottom left, the speed trace: a window of the last `SPEED_PAST_S` seconds and the next
  `SPEED_FUTURE_S` seconds scrolling past a fixed cursor, with the reference, the GTR 15 tolerance
  band (reference max/min within +-1 s, +-2 km/h) and the actual speed up to the cursor, over a strip
  with the whole cycle, its phases and a moving cursor;
* bottom right, the motor operating point moving on the efficiency map (filled contours of
  `MotorMap.efficiency` over motor speed x torque, inside the motoring and generating torque
  envelopes), with a short fading trail.

Cost per frame. Everything that does not move is rendered once with matplotlib (Agg, no pyplot, so it
is safe in a worker thread) into RGBA images, which are turned into premultiplied uint16 layers:
`dst = (dst * (256 - a) + rgb * a) >> 8` is then one pass of integer numpy arithmetic over the panel
rectangles only. The scrolling speed plot is cut from long pre-rendered strips (rendered lazily in
chunks of `_CHUNK_PX` pixels, two variants: with and without the actual trace, so the trace ends at
the cursor). Text that changes (a few digits) is pasted from a glyph atlas: one image per
character of a monospaced font, rendered once. Nothing calls matplotlib per frame except the
rendering of a new strip chunk, about every 200 s of cycle time.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from twin.lab.metrics import TOLERANCE_BAND_KMH, TOLERANCE_WINDOW_S
from twin.lab.metrics import tolerance_band_kmh as metrics_band
from twin.units import MPS_TO_KPH

if TYPE_CHECKING:
    from twin.components import Components

__all__ = [
    "MIN_OVERLAY_SIZE",
    "GlyphAtlas",
    "Overlay",
    "OverlaySignals",
    "tolerance_band_kmh",
]

MIN_OVERLAY_SIZE = (480, 270)
"""Smallest frame (width, height) that gets overlays; below it the text would not be readable."""

TEXT_PX_720P = 21.0
"""Font size (em) of the panels' values at 1280x720, in pixels; the sizes scale with the frame."""

SMALL_PX_720P = 19.0
"""Font size (em) of the smallest overlay text (labels, ticks, legends) at 1280x720, in pixels: DejaVu
Sans has a cap height of 0.73 em, so 19 px gives capitals and digits 13-14 px tall, at least 12 px of
rows at least half covered, readable over every shipped camera (tests/integration/test_render_legibility.py
measures it on rendered frames)."""

SPEED_PAST_S = 45.0
"""Seconds of cycle left of the cursor in the scrolling speed plot."""

SPEED_FUTURE_S = 15.0
"""Seconds of cycle right of the cursor (the reference ahead, as on a driver's aid)."""

TIME_LABEL_EVERY_S = 30.0
"""Cycle time between the speed plot's time labels (a label the window's edge would cut is not drawn)."""

TRAIL_FRAMES = 14
"""Number of earlier operating points drawn as a fading trail on the efficiency map."""

BAND_KMH = TOLERANCE_BAND_KMH  # the GTR 15 band (one home: twin.lab.metrics)
BAND_WINDOW_S = TOLERANCE_WINDOW_S
_OUTSIDE_TOL_KMH = 0.01  # solver noise at standstill is not an excursion
DV_RANGE_KMH = 5.0
"""Half-range of the speed-error gauge next to the speed plot."""

_CHUNK_PX = 2048
_DPI = 100.0
_PT_PER_PX = 72.0 / _DPI

# colours (RGB 0-255)
_PANEL_RGB = (14, 18, 24)
_PANEL_ALPHA = 0.84  # dark enough that text keeps a 4.5:1 contrast over a white background
_TEXT = (236, 238, 240)
_DIM = (184, 190, 198)
_ACTUAL = (255, 150, 30)
_OUTSIDE = (255, 60, 60)
_REFERENCE = (235, 235, 235)
_BAND = (80, 160, 255)
_CURSOR = (255, 214, 60)
_GOOD = (90, 210, 120)
_REGEN = (80, 200, 255)
_DRIVE = (255, 150, 30)


def _hex(rgb: Sequence[int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


# ------------------------------------------------------------------------------------------------
# signals


def _no_negative_zero(x: float, digits: int) -> float:
    """x rounded to `digits`, with the -0.0 that rounding a tiny negative value gives turned into 0.0."""
    return round(float(x), digits) + 0.0


@dataclass(frozen=True)
class OverlaySignals:
    """The logged signals an overlay shows, one row per control step of the run.

    Attributes:
        time_s: control-step times [s] (cycle time), increasing.
        speed_ref_mps: reference speed [m/s].
        speed_mps: actual (roller) speed [m/s].
        gear: engaged gear, 0 = neutral or shifting.
        motor_speed_rad_s: motor shaft speed [rad/s].
        motor_torque_nm: motor shaft torque [N m].
        battery_soc: state of charge [0..1].
        battery_power_w: battery internal power [W], positive discharging.
        phase: cycle phase label per step, or None when the run has no phase information.
        title: one line naming the run (van, cycle, final ratio), drawn in the state panel.
    """

    time_s: np.ndarray
    speed_ref_mps: np.ndarray
    speed_mps: np.ndarray
    gear: np.ndarray
    motor_speed_rad_s: np.ndarray
    motor_torque_nm: np.ndarray
    battery_soc: np.ndarray
    battery_power_w: np.ndarray
    phase: tuple[str, ...] | None = None
    title: str = ""


def tolerance_band_kmh(time_s: np.ndarray, speed_ref_kmh: np.ndarray, band_kmh: float = BAND_KMH,
                       window_s: float = BAND_WINDOW_S) -> tuple[np.ndarray, np.ndarray]:
    """GTR 15 tolerance band: reference max (min) within +-window_s, plus (minus) band_kmh.

    Args:
        time_s: sample times [s], increasing (the window is counted in samples of the mean step).
        speed_ref_kmh: reference speed [km/h].
        band_kmh: speed tolerance [km/h].
        window_s: half-width of the time window [s].

    Returns:
        (lower, upper) edges [km/h]; the lower edge is not below 0.
    """
    lower, upper = metrics_band(time_s, speed_ref_kmh, band_kmh, window_s)  # the same band as the trace metrics
    return np.maximum(lower, 0.0), upper


# ------------------------------------------------------------------------------------------------
# pixel layers and blending


class _Layer:
    """A premultiplied RGBA image at a fixed place in the frame, blended with integer arithmetic."""

    __slots__ = ("x0", "y0", "pm", "inv", "h", "w")

    def __init__(self, rgba: np.ndarray, x0: int = 0, y0: int = 0) -> None:
        a = rgba[..., 3].astype(np.uint16)
        a += a >> 7  # 0..255 -> 0..256, exact at both ends
        self.pm = rgba[..., :3].astype(np.uint16) * a[..., None]
        # the inverse alpha repeated for the three channels: a broadcast (h, w, 1) operand makes
        # numpy's loop five times slower than three contiguous channels
        self.inv = np.repeat((256 - a)[..., None], 3, axis=2)
        self.x0, self.y0 = int(x0), int(y0)
        self.h, self.w = rgba.shape[:2]

    def blend(self, frame: np.ndarray, scratch: np.ndarray) -> None:
        """Composite the layer over `frame` in place (scratch: uint16, at least the layer's size)."""
        _blend_premult(frame[self.y0:self.y0 + self.h, self.x0:self.x0 + self.w], self.pm, self.inv, scratch)


def _rows(a: np.ndarray) -> np.ndarray:
    """(h, w, 3) view -> (h, 3w) view (no copy; the channels of a row are contiguous)."""
    v = a.view()
    v.shape = (a.shape[0], a.shape[1] * a.shape[2])
    return v


def _blend_premult(dst: np.ndarray, pm: np.ndarray, inv: np.ndarray, scratch: np.ndarray) -> None:
    """dst = (dst * inv + pm) >> 8 in place, on (h, w, 3) arrays (scratch: uint16, large enough)."""
    h, w = dst.shape[:2]
    if h == 0 or w == 0:
        return
    d2 = _rows(dst)
    s = scratch.reshape(-1)[: h * w * 3].reshape(h, w * 3)
    np.multiply(d2, _rows(inv), out=s)
    np.add(s, _rows(pm), out=s)
    np.right_shift(s, 8, out=s)
    d2[...] = s


def _blend_alpha(dst: np.ndarray, alpha: np.ndarray, rgb: Sequence[int], opacity: float = 1.0) -> None:
    """Paint a colour through an 8-bit coverage mask (same height/width as dst) in place."""
    a = alpha.astype(np.uint16)
    if opacity < 1.0:
        a = (a * int(round(opacity * 256))) >> 8
    a += a >> 7
    a = a[..., None]
    col = np.asarray(rgb, dtype=np.uint16)
    dst[...] = (dst * (256 - a) + col * a) >> 8


def _fill(frame: np.ndarray, x0: int, y0: int, x1: int, y1: int, rgb: Sequence[int], opacity: float = 1.0) -> None:
    """Fill a clipped rectangle with a colour (opaque, or with a constant opacity)."""
    h, w = frame.shape[:2]
    x0, x1 = max(0, int(x0)), min(w, int(x1))
    y0, y1 = max(0, int(y0)), min(h, int(y1))
    if x1 <= x0 or y1 <= y0:
        return
    dst = frame[y0:y1, x0:x1]
    if opacity >= 1.0:
        dst[...] = rgb
        return
    a = int(round(opacity * 256))
    dst[...] = (dst.astype(np.uint16) * (256 - a) + np.asarray(rgb, dtype=np.uint16) * a) >> 8


def _disc_mask(radius_px: float) -> np.ndarray:
    """Anti-aliased disc coverage (uint8), side 2*ceil(r)+1, centred."""
    r = max(radius_px, 0.5)
    n = int(math.ceil(r)) + 1
    y, x = np.mgrid[-n:n + 1, -n:n + 1]
    d = np.hypot(x, y)
    return (np.clip(r + 0.5 - d, 0.0, 1.0) * 255.0).astype(np.uint8)


def _paste_mask(frame: np.ndarray, mask: np.ndarray, cx: float, cy: float, rgb: Sequence[int],
                opacity: float = 1.0) -> None:
    """Blend a centred mask at (cx, cy), clipped to the frame."""
    mh, mw = mask.shape
    x0 = int(round(cx)) - mw // 2
    y0 = int(round(cy)) - mh // 2
    h, w = frame.shape[:2]
    ax0, ay0 = max(0, -x0), max(0, -y0)
    bx0, by0 = max(0, x0), max(0, y0)
    bx1, by1 = min(w, x0 + mw), min(h, y0 + mh)
    if bx1 <= bx0 or by1 <= by0:
        return
    _blend_alpha(frame[by0:by1, bx0:bx1], mask[ay0:ay0 + (by1 - by0), ax0:ax0 + (bx1 - bx0)], rgb, opacity)


def _figure(width_px: int, height_px: int):  # noqa: ANN202 - (Figure, FigureCanvasAgg)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / _DPI, height_px / _DPI), dpi=_DPI)
    fig.patch.set_alpha(0.0)
    return fig, FigureCanvasAgg(fig)


def _rgba(canvas) -> np.ndarray:  # noqa: ANN001
    canvas.draw()
    return np.array(canvas.buffer_rgba(), dtype=np.uint8, copy=True)


def _fit(text, canvas, max_px: float, min_pt: float = 5.0) -> None:  # noqa: ANN001 - Text, canvas
    """Shrink a matplotlib text until it is at most max_px wide (then cut it with an ellipsis)."""
    renderer = canvas.get_renderer()
    for _ in range(12):
        if text.get_window_extent(renderer=renderer).width <= max_px:
            return
        if text.get_fontsize() * 0.92 < min_pt:
            break
        text.set_fontsize(text.get_fontsize() * 0.92)
    s = text.get_text()
    while len(s) > 1 and text.get_window_extent(renderer=renderer).width > max_px:
        s = s[:-1]
        text.set_text(s.rstrip() + "…")


def _axes_px(fig, x0: int, y0: int, x1: int, y1: int, height_px: int):  # noqa: ANN001, ANN202
    """Axes whose plot area covers the pixel rectangle [x0, x1) x [y0, y1) (rows from the top)."""
    w_fig, h_fig = fig.get_size_inches() * _DPI
    ax = fig.add_axes((x0 / w_fig, (height_px - y1) / h_fig, (x1 - x0) / w_fig, (y1 - y0) / h_fig))
    ax.patch.set_alpha(0.0)
    return ax


# ------------------------------------------------------------------------------------------------
# glyphs


class GlyphAtlas:
    """Pre-rendered characters of a monospaced font, pasted per frame to write changing text.

    Each character is rendered once, centred in a cell of `cell_w` x `cell_h` pixels on a common
    baseline, so a string is just its cells side by side.
    """

    CHARSET = "".join(chr(c) for c in range(32, 127)) + "±η·–°"

    def __init__(self, size_px: float, bold: bool = False, family: str = "DejaVu Sans Mono") -> None:
        """Render the atlas.

        Args:
            size_px: font size (em height) in pixels.
            bold: bold weight.
            family: a monospaced font family known to matplotlib.
        """
        from matplotlib.font_manager import FontProperties
        from matplotlib.transforms import IdentityTransform

        prop = FontProperties(family=family, weight="bold" if bold else "normal", size=size_px * _PT_PER_PX)
        fig, canvas = _figure(64, 64)
        renderer = canvas.get_renderer()
        w10, _, _ = renderer.get_text_width_height_descent("0" * 10, prop, ismath=False)
        _, h_all, d_all = renderer.get_text_width_height_descent(self.CHARSET, prop, ismath=False)
        self.cell_w = int(math.ceil(w10 / 10.0))
        self.cell_h = int(math.ceil(h_all)) + 2
        baseline = int(math.ceil(d_all)) + 1
        n = len(self.CHARSET)
        fig, canvas = _figure(self.cell_w * n, self.cell_h)
        for i, ch in enumerate(self.CHARSET):
            fig.text((i + 0.5) * self.cell_w, baseline, ch, fontproperties=prop, color="white", ha="center",
                     va="baseline", transform=IdentityTransform())
        alpha = _rgba(canvas)[..., 3]
        self._cells = {ch: np.ascontiguousarray(alpha[:, i * self.cell_w:(i + 1) * self.cell_w])
                       for i, ch in enumerate(self.CHARSET)}
        self._blank = np.zeros((self.cell_h, self.cell_w), dtype=np.uint8)
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()

    def mask(self, text: str) -> np.ndarray:
        """Coverage mask (uint8, cell_h x cell_w*len(text)) of a string; unknown characters are blank."""
        hit = self._cache.get(text)
        if hit is not None:
            self._cache.move_to_end(text)
            return hit
        cells = [self._cells.get(ch, self._blank) for ch in text] or [self._blank[:, :0]]
        out = np.concatenate(cells, axis=1)
        self._cache[text] = out
        if len(self._cache) > 1024:
            self._cache.popitem(last=False)
        return out

    def width(self, text: str) -> int:
        """Width of a string in pixels."""
        return self.cell_w * len(text)

    def draw(self, frame: np.ndarray, x: float, y: float, text: str, rgb: Sequence[int] = _TEXT,
             align: str = "left") -> None:
        """Write `text` with its cell top at row y; x is the left edge ("left") or right edge ("right")."""
        m = self.mask(text)
        x0 = int(round(x)) - (m.shape[1] if align == "right" else 0)
        y0 = int(round(y))
        h, w = frame.shape[:2]
        ax0, ay0 = max(0, -x0), max(0, -y0)
        bx0, by0 = max(0, x0), max(0, y0)
        bx1, by1 = min(w, x0 + m.shape[1]), min(h, y0 + m.shape[0])
        if bx1 > bx0 and by1 > by0:
            _blend_alpha(frame[by0:by1, bx0:bx1], m[ay0:ay0 + (by1 - by0), ax0:ax0 + (bx1 - bx0)], rgb)


# ------------------------------------------------------------------------------------------------
# the scrolling speed strip


class _SpeedStrip:
    """The speed plot as one long horizontal strip at `px_per_s`, rendered lazily in chunks."""

    def __init__(self, sig: OverlaySignals, height_px: int, px_per_s: float, v_max_kmh: float, t0_s: float,
                 t1_s: float, font_px: float) -> None:
        self.h = height_px
        self.pps = px_per_s
        self.v_max = v_max_kmh
        self.t_origin = t0_s - SPEED_PAST_S - 1.0
        self.width_px = int(math.ceil((t1_s + SPEED_FUTURE_S + 1.0 - self.t_origin) * px_per_s)) + 1
        self.font_px = font_px
        t = np.asarray(sig.time_s, dtype=float)
        self.t = t
        self.v_ref = np.asarray(sig.speed_ref_mps, dtype=float) * MPS_TO_KPH
        self.v = np.asarray(sig.speed_mps, dtype=float) * MPS_TO_KPH
        self.lo, self.hi = tolerance_band_kmh(t, self.v_ref)
        self.outside = (self.v < self.lo - _OUTSIDE_TOL_KMH) | (self.v > self.hi + _OUTSIDE_TOL_KMH)
        self.phase = sig.phase
        self._chunks: OrderedDict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()

    def col(self, t_s: float) -> float:
        """Strip column of a cycle time."""
        return (t_s - self.t_origin) * self.pps

    def _render_chunk(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        from matplotlib.transforms import blended_transform_factory

        w = _CHUNK_PX
        ta = self.t_origin + k * w / self.pps
        tb = ta + w / self.pps
        fig, canvas = _figure(w, self.h)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.patch.set_alpha(0.0)
        ax.set_axis_off()
        ax.set_xlim(ta, tb)
        ax.set_ylim(0.0, self.v_max)
        i0 = max(0, int(np.searchsorted(self.t, ta - 2.0)) - 1)
        i1 = min(self.t.size, int(np.searchsorted(self.t, tb + 2.0)) + 1)
        sl = slice(i0, i1)
        tt = self.t[sl]
        for v in np.arange(20.0, self.v_max, 20.0):
            ax.axhline(v, color=_hex(_DIM), lw=0.6, alpha=0.35)
        step = 10.0
        trans = blended_transform_factory(ax.transData, ax.transAxes)
        # grid lines every 10 s; their time labels are written per frame (`labels_in`), so that the window's
        # edges never cut one
        for tv in np.arange(math.ceil(ta / step) * step, tb + step, step):
            ax.axvline(tv, color=_hex(_DIM), lw=0.6, alpha=0.30)
        if self.phase is not None and tt.size:
            labels = self.phase[i0:i1]
            for j in range(1, len(labels)):
                if labels[j] != labels[j - 1] and labels[j]:
                    ax.axvline(tt[j], color=_hex(_CURSOR), lw=1.0, alpha=0.6, ls="--")
                    ax.text(tt[j], 0.97, f" {labels[j]}", transform=trans, color=_hex(_CURSOR), ha="left", va="top",
                            fontsize=self.font_px * _PT_PER_PX, family="DejaVu Sans")  # the small size
        if tt.size:
            ax.fill_between(tt, self.lo[sl], self.hi[sl], color=_hex(_BAND), alpha=0.38, lw=0, zorder=2)
            ax.plot(tt, self.v_ref[sl], color=_hex(_REFERENCE), lw=1.1, zorder=3)
        base = _rgba(canvas)
        if tt.size:
            ax.plot(tt, self.v[sl], color=_hex(_ACTUAL), lw=2.0, zorder=4, solid_capstyle="round")
            bad = np.where(self.outside[sl], self.v[sl], np.nan)
            ax.plot(tt, bad, color=_hex(_OUTSIDE), lw=2.4, zorder=5)
        full = _rgba(canvas)
        lb, lf = _Layer(base), _Layer(full)
        return lb.pm, lb.inv, lf.pm, lf.inv

    def labels_in(self, left_col: int, width_px: int, label_w: Callable[[str], int]) -> list[tuple[float, str]]:
        """The time labels (every `TIME_LABEL_EVERY_S`) of the window [left_col, left_col + width_px) that fit
        in it whole: (centre column relative to the window, text)."""
        ta = self.t_origin + left_col / self.pps
        tb = ta + width_px / self.pps
        every = TIME_LABEL_EVERY_S
        out = []
        for tv in np.arange(math.ceil(ta / every) * every, tb + every, every):
            text = f"{tv:.0f} s"
            x = self.col(float(tv)) - left_col
            half = 0.5 * label_w(text)
            if x - half >= 0.0 and x + half <= width_px:
                out.append((x, text))
        return out

    def _chunk(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        hit = self._chunks.get(k)
        if hit is None:
            hit = self._render_chunk(k)
            self._chunks[k] = hit
            if len(self._chunks) > 3:
                self._chunks.popitem(last=False)
        else:
            self._chunks.move_to_end(k)
        return hit

    def blend(self, dst: np.ndarray, left_col: int, split: int, scratch: np.ndarray) -> None:
        """Composite strip columns [left_col, left_col + dst width) over dst.

        Columns before `split` (relative to dst) come from the variant with the actual trace.
        """
        width = dst.shape[1]
        pos = 0
        while pos < width:
            c = left_col + pos
            k, off = divmod(c, _CHUNK_PX)
            n = min(width - pos, _CHUNK_PX - off)
            pm_b, inv_b, pm_f, inv_f = self._chunk(k)
            # the part of [pos, pos + n) before the split uses the full variant
            a = min(max(split - pos, 0), n)
            if a > 0:
                _blend_premult(dst[:, pos:pos + a], pm_f[:, off:off + a], inv_f[:, off:off + a], scratch)
            if n - a > 0:
                _blend_premult(dst[:, pos + a:pos + n], pm_b[:, off + a:off + n], inv_b[:, off + a:off + n], scratch)
            pos += n


# ------------------------------------------------------------------------------------------------
# the overlay


@dataclass(frozen=True)
class _Box:
    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def w(self) -> int:
        return self.x1 - self.x0

    @property
    def h(self) -> int:
        return self.y1 - self.y0


class Overlay:
    """The three data panels of a run video, composited in place on each rendered frame.

    Build it once per video with the frame times; `compose(frame, j)` then draws frame j.
    """

    def __init__(self, width: int, height: int, signals: OverlaySignals, frame_times_s: np.ndarray,
                 components: Components | None = None) -> None:
        """Lay out the panels and render everything static.

        Args:
            width, height: frame size in pixels (at least `MIN_OVERLAY_SIZE`).
            signals: the run's logged signals.
            frame_times_s: cycle time of every frame.
            components: the van's components (`twin.components.build_components`): the motor loss map for
                the efficiency contours and the motor's torque envelopes (None: no map panel).

        Raises:
            ValueError: the frame is smaller than `MIN_OVERLAY_SIZE`.
        """
        if width < MIN_OVERLAY_SIZE[0] or height < MIN_OVERLAY_SIZE[1]:
            raise ValueError(f"overlays need a frame of at least {MIN_OVERLAY_SIZE[0]}x{MIN_OVERLAY_SIZE[1]}")
        self.width, self.height = int(width), int(height)
        self.signals = signals
        self.times = np.asarray(frame_times_s, dtype=float)
        u = min(width / 1280.0, height / 720.0)
        self.font_px = max(9.0, TEXT_PX_720P * u)
        self.small_px = max(8.0, SMALL_PX_720P * u)
        self.margin = max(6, int(round(12 * u)))
        self.atlas = GlyphAtlas(self.font_px, bold=True)
        self.atlas_big = GlyphAtlas(2.4 * self.font_px, bold=True)
        self.atlas_small = GlyphAtlas(self.small_px)  # the speed strip's time labels
        self._frame_values()
        self._layout(components is not None)
        self._render_static(components)
        self._scratch = np.empty((height, width, 3), dtype=np.uint16)
        self._dot = _disc_mask(max(3.0, 6.0 * u))
        self._dot_ring = _disc_mask(max(4.0, 8.0 * u))
        self._trail = [_disc_mask(max(1.5, (2.0 + 3.0 * (i / TRAIL_FRAMES)) * u)) for i in range(TRAIL_FRAMES)]
        self._cursor_dot = _disc_mask(max(2.5, 4.5 * u))

    # -------------------------------------------------------------------------------------------
    # set-up

    @property
    def boxes(self) -> list[tuple[int, int, int, int]]:
        """Panel rectangles (x0, y0, x1, y1) in pixels; the rest of the frame is left untouched."""
        return [(b.x0, b.y0, b.x1, b.y1) for b in self._panels]

    def _frame_values(self) -> None:
        s = self.signals
        t = np.asarray(s.time_s, dtype=float)
        ft = np.clip(self.times, t[0], t[-1])

        def lin(x: np.ndarray) -> np.ndarray:
            return np.interp(ft, t, np.asarray(x, dtype=float))

        idx = np.clip(np.searchsorted(t, ft, side="right") - 1, 0, t.size - 1)
        self.f_v = lin(s.speed_mps) * MPS_TO_KPH
        self.f_vref = lin(s.speed_ref_mps) * MPS_TO_KPH
        self.f_w = lin(s.motor_speed_rad_s)
        self.f_tq = lin(s.motor_torque_nm)
        self.f_soc = lin(s.battery_soc)
        self.f_pb = lin(s.battery_power_w)
        self.f_gear = np.asarray(s.gear)[idx].astype(int)
        self.f_phase = [s.phase[i] for i in idx] if s.phase is not None else None
        lo, hi = tolerance_band_kmh(t, np.asarray(s.speed_ref_mps, dtype=float) * MPS_TO_KPH)
        self.f_outside = ((self.f_v < np.interp(ft, t, lo) - _OUTSIDE_TOL_KMH)
                          | (self.f_v > np.interp(ft, t, hi) + _OUTSIDE_TOL_KMH))
        self.t_first, self.t_last = float(t[0]), float(t[-1])
        v_all = max(float(np.max(s.speed_ref_mps)), float(np.max(s.speed_mps))) * MPS_TO_KPH
        self.v_max = max(20.0, math.ceil((v_all + 8.0) / 20.0) * 20.0)
        p_abs = float(np.max(np.abs(s.battery_power_w))) if t.size else 1.0
        self.p_gauge_w = max(5000.0, math.ceil(p_abs / 10000.0) * 10000.0)

    def _layout(self, with_map: bool) -> None:
        W, H, m = self.width, self.height, self.margin
        fp = self.font_px
        row = int(round(1.55 * fp))
        cw = self.atlas.cell_w
        info_w = int(32 * cw + 2 * m)
        info_h = int(round(1.35 * self.small_px)) + 6 * row + int(1.2 * m)
        self.row_h = row
        self.info = _Box(m, m, min(W - m, m + info_w), min(H - m, m + info_h))
        sp_h = int(round(0.26 * H))
        sp_w = int(round(0.60 * W)) - m
        self.speed = _Box(m, H - m - sp_h, m + sp_w, H - m)
        pad = max(4, int(round(0.5 * fp)))
        title_h = int(round(1.5 * self.small_px))
        ylab_w = int(round(3.2 * self.small_px * 0.62 + 2.2 * self.small_px))
        ov_h = max(12, int(round(0.17 * sp_h)))
        gauge_w = int(round(1.6 * fp))
        plot_x0 = self.speed.x0 + ylab_w + pad
        plot_x1 = self.speed.x1 - 3 * pad - gauge_w - int(round(2.2 * self.small_px))
        plot_y0 = self.speed.y0 + title_h + pad
        ov_y1 = self.speed.y1 - pad
        ov_y0 = ov_y1 - ov_h
        plot_y1 = ov_y0 - pad
        self.plot = _Box(plot_x0, plot_y0, plot_x1, plot_y1)
        self.overview = _Box(plot_x0, ov_y0, plot_x1, ov_y1)
        gx1 = self.speed.x1 - pad - int(round(2.2 * self.small_px))
        self.gauge = _Box(gx1 - gauge_w, plot_y0, gx1, ov_y1)
        self.cursor_col = int(round(self.plot.w * SPEED_PAST_S / (SPEED_PAST_S + SPEED_FUTURE_S)))
        self._panels = [self.info, self.speed]
        self.map = None
        self.map_plot = None
        if with_map:
            # top right: the bottom right stays free for the wheels and rollers
            mw = min(int(round(0.38 * W)), W - 3 * m - self.info.x1)
            mh = int(round(0.34 * H))
            self.map = _Box(W - m - mw, m, W - m, m + mh)
            self.map_plot = _Box(self.map.x0 + int(round(4.6 * self.small_px)), self.map.y0 + title_h + pad,
                                 self.map.x1 - 2 * pad, self.map.y1 - int(round(2.6 * self.small_px)))
            if mw > 8 * self.small_px:
                self._panels.append(self.map)
            else:
                self.map = self.map_plot = None

    def _render_static(self, components: Components | None) -> None:
        from matplotlib.patches import FancyBboxPatch

        W, H = self.width, self.height
        fig, canvas = _figure(W, H)
        fs = self.small_px * _PT_PER_PX
        fsl = self.font_px * _PT_PER_PX
        for b in self._panels:
            fig.patches.append(FancyBboxPatch(
                (b.x0 / W, 1.0 - b.y1 / H), b.w / W, b.h / H, boxstyle=f"round,pad=0,rounding_size={0.006}",
                transform=fig.transFigure, facecolor=_hex(_PANEL_RGB), alpha=_PANEL_ALPHA, edgecolor="none",
                zorder=-1))  # below the axes (zorder 0): a panel drawn over them hid their tick labels
        # state panel: title and labels (values are drawn per frame)
        b = self.info
        m = self.margin
        title = fig.text((b.x0 + m) / W, 1.0 - (b.y0 + 0.5 * m) / H, self.signals.title, color=_hex(_DIM),
                         fontsize=fs, family="DejaVu Sans", ha="left", va="top")
        _fit(title, canvas, b.w - 2 * m, min_pt=fs)  # too long: cut with an ellipsis, never smaller
        y_rows = b.y0 + int(0.5 * m) + int(round(1.35 * self.small_px)) + int(0.4 * m)
        self.info_rows = [y_rows + i * self.row_h for i in range(6)]
        labels = ("time", "speed", "gear", "SOC", "battery", "motor")
        for yr, lab in zip(self.info_rows, labels, strict=True):
            fig.text((b.x0 + m) / W, 1.0 - (yr + 0.5 * self.atlas.cell_h) / H, lab, color=_hex(_DIM),
                     fontsize=fsl, family="DejaVu Sans", ha="left", va="center")
        self.value_x = b.x0 + m + 8 * self.atlas.cell_w
        # speed panel
        sb, p, ov = self.speed, self.plot, self.overview
        head = fig.text((sb.x0 + m) / W, 1.0 - (sb.y0 + 0.35 * m) / H, "speed [km/h]", color=_hex(_TEXT),
                        fontsize=fs, family="DejaVu Sans", ha="left", va="top")
        x_leg = sb.x0 + m + head.get_window_extent(renderer=canvas.get_renderer()).width + 1.5 * self.small_px
        room = p.x1 - x_leg
        legend = [("reference", _REFERENCE), (f"±{BAND_KMH:g} km/h band", _BAND), ("actual", _ACTUAL),
                  ("outside", _OUTSIDE)]
        # shrink the legend's font until it fits between the heading and the end of the plot
        size = fs
        for _ in range(8):
            items = [fig.text(0, 0, "━ " + text, fontsize=size, family="DejaVu Sans") for text, _ in legend]
            widths = [t.get_window_extent(renderer=canvas.get_renderer()).width for t in items]
            for t in items:
                t.remove()
            gap = 0.6 * size / _PT_PER_PX
            if sum(widths) + gap * (len(widths) - 1) <= room or size * 0.9 < fs:  # never below the small size
                break
            size *= 0.9
        x = x_leg
        for (text, col), wd in zip(legend, widths, strict=True):
            if x + wd > p.x1 + 1:
                break
            fig.text(x / W, 1.0 - (sb.y0 + 0.35 * m) / H, "━ " + text, color=_hex(col), fontsize=size,
                     family="DejaVu Sans", ha="left", va="top")
            x += wd + gap
        ax = _axes_px(fig, p.x0, p.y0, p.x1, p.y1, H)
        ax.set_xlim(0, 1)
        ax.set_ylim(0.0, self.v_max)
        ax.set_xticks([])
        step = 20.0 if self.v_max <= 140 else 40.0
        ax.set_yticks(np.arange(0.0, self.v_max + 1e-9, step))
        ax.tick_params(axis="y", colors=_hex(_DIM), labelsize=fs, length=2, pad=2)
        for sp in ax.spines.values():
            sp.set_color(_hex(_DIM))
            sp.set_alpha(0.5)
        # speed-error gauge with the +-band
        g = self.gauge
        axg = _axes_px(fig, g.x0, g.y0, g.x1, g.y1, H)
        axg.set_xlim(0.0, 1.0)
        axg.set_ylim(-DV_RANGE_KMH, DV_RANGE_KMH)
        axg.axhspan(-BAND_KMH, BAND_KMH, color=_hex(_BAND), alpha=0.38, lw=0)
        axg.axhline(0.0, color=_hex(_REFERENCE), lw=1.0)
        axg.set_xticks([])
        axg.yaxis.tick_right()
        axg.set_yticks([-4.0, -2.0, 0.0, 2.0, 4.0])
        axg.tick_params(axis="y", colors=_hex(_DIM), labelsize=fs, length=2, pad=1)
        for sp in axg.spines.values():
            sp.set_color(_hex(_DIM))
            sp.set_alpha(0.5)
        fig.text((g.x0 + 0.5 * g.w) / W, 1.0 - (sb.y0 + 0.35 * m) / H, "Δv", color=_hex(_TEXT), fontsize=fs,
                 family="DejaVu Sans", ha="center", va="top")
        self.dv_to_row = (g.h - 1) / (2.0 * DV_RANGE_KMH)
        # overview: the whole run
        axo = _axes_px(fig, ov.x0, ov.y0, ov.x1, ov.y1, H)
        axo.set_xlim(self.t_first, self.t_last)
        axo.set_ylim(0.0, self.v_max)
        axo.set_axis_off()
        sig = self.signals
        axo.fill_between(sig.time_s, 0.0, np.asarray(sig.speed_ref_mps) * MPS_TO_KPH, color=_hex(_DIM), alpha=0.45,
                         lw=0)
        axo.plot(sig.time_s, np.asarray(sig.speed_ref_mps) * MPS_TO_KPH, color=_hex(_REFERENCE), lw=0.6, alpha=0.8)
        if sig.phase is not None:
            lab = sig.phase
            starts = [0] + [j for j in range(1, len(lab)) if lab[j] != lab[j - 1]]
            for j in starts:
                if j > 0:
                    axo.axvline(sig.time_s[j], color=_hex(_CURSOR), lw=0.8, alpha=0.7)
                if lab[j]:
                    axo.text(sig.time_s[j], self.v_max * 0.95, " " + lab[j], color=_hex(_CURSOR), fontsize=fs,
                             family="DejaVu Sans", ha="left", va="top")
        self.ov_a = ov.w / max(self.t_last - self.t_first, 1e-9)
        # motor map
        if self.map is not None and self.map_plot is not None:
            self._render_map(fig, components)
        self._static = _Layer(_rgba(canvas))
        # the static layer is blended panel by panel (the rest is transparent)
        self._static_parts = []
        for bx in self._panels:
            rgba_pm = self._static.pm[bx.y0:bx.y1, bx.x0:bx.x1]
            inv = self._static.inv[bx.y0:bx.y1, bx.x0:bx.x1]
            self._static_parts.append((bx, rgba_pm, inv))
        pps = self.plot.w / (SPEED_PAST_S + SPEED_FUTURE_S)
        self.strip = _SpeedStrip(self.signals, self.plot.h, pps, self.v_max, self.t_first, self.t_last, self.small_px)
        self.v_to_row = (self.plot.h - 1) / self.v_max

    def _render_map(self, fig, components: Components) -> None:  # noqa: ANN001
        H, W = self.height, self.width
        fs = self.small_px * _PT_PER_PX
        mb, mp = self.map, self.map_plot
        m = self.margin
        title = fig.text((mb.x0 + m) / W, 1.0 - (mb.y0 + 0.35 * m) / H, "motor on its efficiency map",
                         color=_hex(_TEXT), fontsize=fs, family="DejaVu Sans", ha="left", va="top")
        # the efficiency readout ("η 81.9 %") takes the title line's right end
        _fit(title, fig.canvas, mb.w - 3 * m - self.atlas.width("η 00.0 %"), min_pt=fs)
        ax = _axes_px(fig, mp.x0, mp.y0, mp.x1, mp.y1, H)
        motor, motor_map = components.params.motor, components.motor_map
        w_max = motor.max_speed_rad_s * 1.04
        t_hi = 1.08 * max(motor.peak_torque_nm, 1.0)
        t_lo = -1.08 * max(motor.regen_peak_torque_nm, 0.0) if motor.regen_peak_torque_nm > 0 else -0.1 * t_hi
        rpm = 60.0 / (2.0 * math.pi)
        ws = np.linspace(0.0, w_max, 241)
        ts = np.linspace(t_lo, t_hi, 241)
        S, T = np.meshgrid(ws, ts)
        with np.errstate(invalid="ignore", divide="ignore"):
            eta = np.asarray(motor_map.efficiency(S, T), dtype=float)
        env_hi = np.asarray(components.drive_torque_limit_nm(ws))
        env_lo = np.asarray(components.regen_torque_limit_nm(ws))
        inside = (T <= env_hi[None, :]) & (T >= -env_lo[None, :])
        eta = np.where(inside, eta, np.nan)
        levels = [0.0, 0.5, 0.6, 0.7, 0.75, 0.8, 0.83, 0.85, 0.87, 0.88, 0.89, 0.9, 0.91, 1.0]
        from matplotlib.colors import BoundaryNorm
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        cf = ax.contourf(S * rpm, T, eta, levels=levels, cmap=cmap, norm=BoundaryNorm(levels, cmap.N), alpha=0.92,
                         antialiased=True)
        cs = ax.contour(S * rpm, T, eta, levels=[0.7, 0.8, 0.85, 0.88], colors="white", linewidths=0.6, alpha=0.8)
        from matplotlib import patheffects

        for lab in ax.clabel(cs, fmt=lambda x: f"{100 * x:.0f}%", fontsize=fs, inline=True, colors="white"):
            lab.set_path_effects([patheffects.withStroke(linewidth=2.0, foreground="black")])  # legible on light fills
        del cf
        ax.plot(ws * rpm, env_hi, color="white", lw=1.2)
        ax.plot(ws * rpm, -env_lo, color="white", lw=1.2)
        ax.axhline(0.0, color=_hex(_DIM), lw=0.6)
        ax.set_xlim(0.0, w_max * rpm)
        ax.set_ylim(t_lo, t_hi)
        ax.set_xlabel("motor speed [rpm]", color=_hex(_TEXT), fontsize=fs, labelpad=1)
        ax.set_ylabel("torque [N m]", color=_hex(_TEXT), fontsize=fs, labelpad=0)
        ax.tick_params(colors=_hex(_DIM), labelsize=fs, length=2, pad=1)
        for sp in ax.spines.values():
            sp.set_color(_hex(_DIM))
            sp.set_alpha(0.5)
        self.map_ax = (0.0, w_max, t_lo, t_hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.f_eta = np.asarray(motor_map.efficiency(self.f_w, self.f_tq), dtype=float)

    # -------------------------------------------------------------------------------------------
    # per frame

    def _map_px(self, w: float, tq: float) -> tuple[float, float]:
        mp = self.map_plot
        w0, w1, t0, t1 = self.map_ax
        x = mp.x0 + (min(max(w, w0), w1) - w0) / (w1 - w0) * (mp.w - 1)
        y = mp.y1 - 1 - (min(max(tq, t0), t1) - t0) / (t1 - t0) * (mp.h - 1)
        return x, y

    def compose(self, frame: np.ndarray, j: int) -> None:
        """Draw the overlays of frame j onto `frame` (H x W x 3 uint8, modified in place)."""
        sc = self._scratch
        for bx, pm, inv in self._static_parts:
            _blend_premult(frame[bx.y0:bx.y1, bx.x0:bx.x1], pm, inv, sc)
        t = float(self.times[j])
        self._draw_speed(frame, j, t)
        if self.map is not None:
            self._draw_map(frame, j)
        self._draw_info(frame, j, t)

    def _draw_speed(self, frame: np.ndarray, j: int, t: float) -> None:
        p = self.plot
        left = int(round(self.strip.col(t))) - self.cursor_col
        lab = self.atlas_small  # the time labels first: the strip's curves are drawn over them
        for x, text in self.strip.labels_in(left, p.w, lab.width):
            lab.draw(frame, p.x0 + x - 0.5 * lab.width(text), p.y1 - lab.cell_h - 2, text, _DIM)
        self.strip.blend(frame[p.y0:p.y1, p.x0:p.x1], left, self.cursor_col + 1, self._scratch)
        cx = p.x0 + self.cursor_col
        _fill(frame, cx, p.y0, cx + max(1, int(self.font_px / 10)), p.y1, _CURSOR, 0.85)
        v = self.f_v[j]
        cy = p.y1 - 1 - min(max(v, 0.0), self.v_max) * self.v_to_row
        _paste_mask(frame, self._cursor_dot, cx, cy, _OUTSIDE if self.f_outside[j] else _ACTUAL)
        # speed error against the band
        g = self.gauge
        dv = min(max(v - self.f_vref[j], -DV_RANGE_KMH), DV_RANGE_KMH)
        gy = g.y1 - 1 - (dv + DV_RANGE_KMH) * self.dv_to_row
        th = max(2, int(round(self.font_px / 6)))
        _fill(frame, g.x0 + 1, gy - th // 2, g.x1 - 1, gy - th // 2 + th, _OUTSIDE if self.f_outside[j] else _ACTUAL)
        # overview: visible window and cursor
        ov = self.overview
        x_now = ov.x0 + (t - self.t_first) * self.ov_a
        xa = ov.x0 + (t - SPEED_PAST_S - self.t_first) * self.ov_a
        xb = ov.x0 + (t + SPEED_FUTURE_S - self.t_first) * self.ov_a
        _fill(frame, max(ov.x0, xa), ov.y0, min(ov.x1, xb), ov.y1, _BAND, 0.28)
        _fill(frame, x_now, ov.y0, x_now + max(1, int(self.font_px / 10)), ov.y1, _CURSOR)

    def _draw_map(self, frame: np.ndarray, j: int) -> None:
        n = min(TRAIL_FRAMES, j)
        for i in range(n, 0, -1):
            k = j - i
            x, y = self._map_px(self.f_w[k], self.f_tq[k])
            fade = 0.25 + 0.5 * (1 - i / TRAIL_FRAMES)
            _paste_mask(frame, self._trail[TRAIL_FRAMES - i], x, y, (255, 255, 255), fade)
        x, y = self._map_px(self.f_w[j], self.f_tq[j])
        _paste_mask(frame, self._dot_ring, x, y, (20, 20, 20))
        _paste_mask(frame, self._dot, x, y, _DRIVE if self.f_tq[j] >= 0 else _REGEN)
        eta = self.f_eta[j]
        text = f"η {100.0 * eta:4.1f} %" if math.isfinite(eta) and eta > 0.0 else "η   -- %"
        self.atlas.draw(frame, self.map.x1 - self.margin, self.map.y0 + 0.25 * self.margin, text, _TEXT, align="right")

    def _draw_info(self, frame: np.ndarray, j: int, t: float) -> None:
        a = self.atlas
        x = self.value_x
        rows = self.info_rows
        b = self.info
        m = self.margin
        # time and phase
        a.draw(frame, x, rows[0], f"{t:7.1f} s")
        a.draw(frame, x + a.width("0000000 s "), rows[0], f"/{self.t_last:.0f} s", _DIM)
        if self.f_phase is not None and self.f_phase[j]:
            a.draw(frame, b.x1 - m, rows[0], self.f_phase[j], _CURSOR, align="right")
        # speed
        v, vr = self.f_v[j], self.f_vref[j]
        a.draw(frame, x, rows[1], f"{_no_negative_zero(v, 1):6.1f} km/h")  # standstill is 0.0, not -0.0
        a.draw(frame, b.x1 - m, rows[1], f"ref {_no_negative_zero(vr, 1):5.1f}", _DIM, align="right")
        # gear
        g = int(self.f_gear[j])
        big = self.atlas_big
        gear_text = str(g) if g > 0 else "N"
        a.draw(frame, x, rows[2], "shifting" if g == 0 and v > 0.5 else "", _DIM)
        big.draw(frame, b.x1 - m, rows[2] - 0.55 * (big.cell_h - a.cell_h), gear_text, _CURSOR if g else _DIM,
                 align="right")
        # SOC with a gauge
        soc = self.f_soc[j]
        a.draw(frame, x, rows[3], f"{100.0 * soc:6.2f} %")
        gx0 = x + a.width("000.00 % ")
        gx1 = b.x1 - m - big.cell_w - m
        gy0 = rows[3] + int(0.25 * a.cell_h)
        gy1 = rows[3] + int(0.75 * a.cell_h)
        if gx1 > gx0 + 4:
            _fill(frame, gx0, gy0, gx1, gy1, _DIM, 0.35)
            _fill(frame, gx0, gy0, gx0 + (gx1 - gx0) * min(max(soc, 0.0), 1.0), gy1, _GOOD)
        # battery power, centre-zero gauge
        pb = self.f_pb[j]
        a.draw(frame, x, rows[4], f"{pb / 1000.0:+6.1f} kW")
        gy0 = rows[4] + int(0.25 * a.cell_h)
        gy1 = rows[4] + int(0.75 * a.cell_h)
        if gx1 > gx0 + 4:
            mid = 0.5 * (gx0 + gx1)
            _fill(frame, gx0, gy0, gx1, gy1, _DIM, 0.35)
            frac = min(max(pb / self.p_gauge_w, -1.0), 1.0)
            xe = mid + frac * 0.5 * (gx1 - gx0)
            _fill(frame, min(mid, xe), gy0, max(mid, xe), gy1, _DRIVE if pb >= 0 else _REGEN)
            _fill(frame, mid, gy0 - 2, mid + 1, gy1 + 2, _TEXT)
        # motor
        w, tq = self.f_w[j], self.f_tq[j]
        a.draw(frame, x, rows[5], f"{w * 60.0 / (2.0 * math.pi):5.0f} rpm {tq:+6.1f} N m")
