from __future__ import annotations

import contextlib
import imageio_ffmpeg
import numpy as np

from twin.render.frames import QualityPreset


_ENCODE_NS_PER_PX = {"ultrafast": 5.0, "superfast": 9.5, "veryfast": 11.5, "faster": 18.0}
"""Wall time of libx264 per pixel and frame on the 2-core machine (fed from memory), by preset."""


class EncoderError(RuntimeError):
    """ffmpeg failed while writing the video (its last message is in the text)."""


class _FFmpeg:
    """H.264 encoder: raw RGB frames piped into imageio-ffmpeg's bundled ffmpeg."""

    def __init__(self, path: str, width: int, height: int, fps: float, preset: QualityPreset) -> None:
        import subprocess
        import tempfile
        from fractions import Fraction

        pick = getattr(getattr(imageio_ffmpeg, "_io", None), "get_first_available_h264_encoder", None)
        codec = pick() if pick is not None else "libx264"  # libx264 in the bundled ffmpeg
        rate = str(Fraction(fps).limit_denominator(1001))
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-hide_banner", "-loglevel", "error", "-f", "rawvideo",
               "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", rate, "-i", "-", "-an", "-c:v", codec]
        peak = preset.max_kbps(width, height, fps)
        if codec == "libx264":
            cmd += ["-preset", preset.x264_preset, "-crf", str(preset.crf)]
            if peak is not None:  # constant quality up to a peak rate (x264's VBV over a 2-s buffer)
                cmd += ["-maxrate", f"{peak}k", "-bufsize", f"{2 * peak}k"]
        else:
            cmd += ["-b:v", f"{peak if peak is not None else max(1, int(width * height * fps * 0.1 / 1000))}k"]
        cmd += ["-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", path]
        self._err = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._err,
                                      bufsize=0)

    def write(self, frame: np.ndarray) -> None:
        """Send one C-contiguous H x W x 3 uint8 frame."""
        try:
            self._proc.stdin.write(memoryview(frame).cast("B"))
        except (BrokenPipeError, OSError):
            self.close()  # raises with ffmpeg's message

    def close(self) -> None:
        """Finish the file; raises EncoderError with ffmpeg's last message when it failed."""
        p = self._proc
        if p.stdin and not p.stdin.closed:
            with contextlib.suppress(OSError):
                p.stdin.close()
        rc = p.wait()
        if rc != 0:
            self._err.seek(0)
            text = self._err.read().decode(errors="replace").strip().splitlines()
            self._err.close()
            raise EncoderError(f"ffmpeg failed (exit {rc}): {text[-1] if text else 'no message'}")
        self._err.close()

    def kill(self) -> None:
        """Stop ffmpeg at once (on an error or interrupt)."""
        with contextlib.suppress(OSError):
            self._proc.kill()
        with contextlib.suppress(Exception):
            self._proc.wait(timeout=5)
        with contextlib.suppress(Exception):
            self._err.close()
