"""Video file size at the default settings (issue 18: a 2-minute 720p clip under 15 MB).

    python benchmarks/video_size.py                 # the whole NEDC at the defaults (118 s of video) + A/B clip
    python benchmarks/video_size.py --clip-only     # only the A/B clip (20 s of video, a minute or two)

The whole NEDC is rendered as `twin run dyno --cycle nedc --fr 4.3 --video FILE` renders it (1280x720,
30 fps, auto speedup 10, orbit camera, draft, overlays). The A/B clip renders the same 20 s of video
(the EUDC, 780-980 s of the cycle) with the draft preset as shipped and with its peak rate removed, so
that the two sizes come from one machine and one moment. Prints the sizes, bit rates and wall times.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

LIMIT_MB_PER_2MIN = 15.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clip-only", action="store_true", help="render only the 20-s A/B clip")
    args = ap.parse_args()

    import twin
    from twin import render
    from twin.forward import run_forward
    from twin.render import frames

    p = twin.load_vehicle().with_final_ratio(4.3)
    res = run_forward(p, twin.load_cycle("nedc"), "dyno")
    record = render.RunRecord.from_result(res, p)
    shipped = frames.QUALITY_PRESETS["draft"]
    print(f"draft preset: x264 {shipped.x264_preset}, CRF {shipped.crf}, peak {shipped.max_kbps(1280, 720, 30)} "
          f"kbit/s at 1280x720 30 fps")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        def one(label: str, settings: render.VideoSettings, preset: frames.QualityPreset) -> None:
            frames.QUALITY_PRESETS["draft"] = preset
            try:
                t0 = time.perf_counter()
                rep = render.render_video(os.path.join(tmp, f"{len(rows)}.mp4"), "dyno", p, record, settings,
                                          progress=False, log=None)
                wall = time.perf_counter() - t0
            finally:
                frames.QUALITY_PRESETS["draft"] = shipped
            mb = rep.size_bytes / 1e6
            kbps = rep.size_bytes * 8 / 1000 / rep.video_s
            per_2min = mb * 120.0 / rep.video_s
            rows.append((label, rep.n_frames, rep.video_s, mb, kbps, per_2min, wall))
            print(f"{label:<44} {rep.n_frames:5d} frames {rep.video_s:6.1f} s  {mb:6.2f} MB  {kbps:6.0f} kbit/s  "
                  f"{per_2min:6.2f} MB per 2 min  {wall:6.1f} s wall", flush=True)

        clip = render.VideoSettings(start_s=780.0, end_s=980.0, speedup=10.0)
        one("A/B clip, draft as shipped (peak rate)", clip, shipped)
        one("A/B clip, draft without the peak rate", clip, dataclasses.replace(shipped, max_kbps_720p30=None))
        if not args.clip_only:
            one("whole NEDC at the defaults", render.VideoSettings(), shipped)
    worst = max(r[5] for r in rows if "without" not in r[0])
    print(f"largest size per 2 min at the defaults: {worst:.2f} MB (limit {LIMIT_MB_PER_2MIN:g} MB)")
    return 0 if worst < LIMIT_MB_PER_2MIN else 1


if __name__ == "__main__":
    raise SystemExit(main())
