"""The overlay text is legible at every shipped camera (issue 18): measured on rendered frames.

For each camera of the dyno scene (its own, the van's and the free `orbit` / `track`) one 1280x720 frame
(the default size) is rendered with the overlays. Where the text is comes from the same overlay composed
over a black frame (the panels are near black there, the text is not). Measured in three places that
hold only capitals and digits (the state panel's "SOC" label, the speed plot's tick labels, the speed
gauge's tick labels): the height of each text line in pixel rows at least half covered by a glyph, which
for capitals and digits is their cap height, must be at least `MIN_CAP_PX`; and over the camera's picture the text must keep a contrast
ratio of at least `MIN_CONTRAST` (WCAG's 4.5:1) against the brightest tenth of the panel behind it.
"""

from __future__ import annotations

import numpy as np
import pytest

from twin import render  # first: chooses MUJOCO_GL before mujoco is imported
from twin.cycles import Cycle

GL_OK, GL_MESSAGE = render.gl_status()
pytestmark = [pytest.mark.render, pytest.mark.skipif(not GL_OK, reason=f"no OpenGL context: {GL_MESSAGE}")]

MIN_CAP_PX = 12
MIN_CONTRAST = 4.5
SIZE = (1280, 720)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """Relative luminance (sRGB, WCAG 2) of uint8 pixels."""
    c = rgb.astype(float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin @ np.array([0.2126, 0.7152, 0.0722])


def _line_heights(text_mask: np.ndarray) -> list[int]:
    """Heights of the runs of rows that hold text pixels (one per text line)."""
    rows = text_mask.any(axis=1)
    heights, n = [], 0
    for r in rows:
        if r:
            n += 1
        elif n:
            heights.append(n)
            n = 0
    if n:
        heights.append(n)
    return heights


@pytest.fixture(scope="module")
def frames(van_params):  # noqa: ANN001, ANN201
    """A 20 s forward run with two phases, its overlay and one rendered frame per camera."""
    from twin.forward import run_forward
    from twin.forward.sim import build_model
    from twin.render.scene import camera_names
    from twin.render.video import _overlay_for

    t = np.array([0.0, 2.0, 9.0, 14.0, 19.0, 20.0])
    v = np.array([0.0, 0.0, 40.0, 40.0, 0.0, 0.0]) / 3.6
    phase = ("low", "low", "low", "high", "high", "high")  # a phase change: the speed strip labels it
    result = run_forward(van_params, Cycle("ramp", t, v, phase=phase), "dyno")
    record = render.RunRecord.from_result(result, van_params)
    t_s = 12.0
    overlay = _overlay_for(record, van_params, *SIZE, np.array([t_s]))
    assert overlay is not None
    black = np.zeros((SIZE[1], SIZE[0], 3), dtype=np.uint8)
    overlay.compose(black, 0)
    shots = {}
    for cam in camera_names(build_model("dyno", van_params)[0]):
        s = render.VideoSettings(camera=cam, width=SIZE[0], height=SIZE[1])
        shots[cam] = render.render_still(None, "dyno", van_params, record, t_s, s)
    return overlay, black, shots


def _regions(ov) -> dict[str, tuple[slice, slice]]:  # noqa: ANN001
    """(rows, cols) of three places with capitals and digits only."""
    soc = ov.info_rows[3]
    return {
        "state panel label 'SOC'": (slice(soc, soc + ov.row_h), slice(ov.info.x0 + 1, ov.value_x)),
        "speed plot ticks": (slice(ov.plot.y0 - ov.row_h, ov.plot.y1 + ov.row_h), slice(ov.speed.x0 + 1, ov.plot.x0)),
        "speed gauge ticks": (slice(ov.gauge.y0 - ov.row_h, ov.gauge.y1 + ov.row_h),
                              slice(ov.gauge.x1 + 1, ov.speed.x1 - 1)),
    }


def test_the_overlay_text_is_at_least_12_px_tall(frames) -> None:  # noqa: ANN001
    ov, black, _ = frames
    lum = _luminance(black)
    for name, (rows, cols) in _regions(ov).items():
        part = lum[rows, cols]
        heights = _line_heights(part > 0.5 * part.max())  # rows where a glyph covers at least half a pixel
        assert heights, f"{name}: no text found"
        assert min(heights) >= MIN_CAP_PX, f"{name}: text lines {heights} px tall, want >= {MIN_CAP_PX}"
    # the numbers behind it: the smallest font is 19 px at 720p, the glyphs' capitals measured from the atlas
    cap = _line_heights(ov.atlas.mask("H") > 128)
    assert cap and cap[0] >= MIN_CAP_PX


def test_the_overlay_text_keeps_its_contrast_at_every_camera(frames) -> None:  # noqa: ANN001
    ov, black, shots = frames
    assert {"front_quarter", "wheel_closeup", "top", "side", "rear_quarter", "chase", "orbit", "track"} <= set(shots)
    lum_black = _luminance(black)
    for cam, img in shots.items():
        lum = _luminance(img)
        for name, (rows, cols) in _regions(ov).items():
            core = lum_black[rows, cols] > 0.6 * lum_black[rows, cols].max()  # the glyphs' inner pixels
            text_any = lum_black[rows, cols] > 0.01
            near = np.zeros_like(text_any)  # the text and a 2-px ring around it: not the background
            for dy in (-2, -1, 0, 1, 2):
                for dx in (-2, -1, 0, 1, 2):
                    near |= np.roll(np.roll(text_any, dy, axis=0), dx, axis=1)
            region = lum[rows, cols]
            text_l = float(np.median(region[core]))
            back_l = float(np.percentile(region[~near], 90))
            ratio = (text_l + 0.05) / (back_l + 0.05)
            assert ratio >= MIN_CONTRAST, f"camera {cam}, {name}: contrast {ratio:.2f}:1, want >= {MIN_CONTRAST}:1"
