from __future__ import annotations
import mujoco
import numpy as np

from twin.errors import TwinInputError, param
from twin.render.frames import FREE_CAMERAS, ORBIT_PERIOD_S, QUALITY_PRESETS, QualityPreset
from twin.render.gl import _open_renderer


# ------------------------------------------------------------------------------------------------
# cameras and the scene renderer


def camera_names(model: mujoco.MjModel) -> list[str]:
    """The scene's named cameras followed by the free ones (`FREE_CAMERAS`)."""
    names = [model.camera(i).name for i in range(model.ncam)]
    return [n for n in names if n] + list(FREE_CAMERAS)


def _check_camera(name: str, valid: list[str]) -> None:
    if name not in valid:
        raise TwinInputError(f"{param('camera')}: unknown camera '{name}'; valid cameras: {', '.join(valid)}")


class _CameraRig:
    """A named scene camera, or a free camera that orbits / tracks the van's chassis."""

    def __init__(self, model: mujoco.MjModel, name: str) -> None:
        _check_camera(name, camera_names(model))
        self.name = name
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
        self.cam: int | mujoco.MjvCamera
        if name not in FREE_CAMERAS:
            self.cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            return
        cam = mujoco.MjvCamera()
        mujoco.mjv_defaultFreeCamera(model, cam)
        if name == "track" and self.body >= 0:
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self.body
            cam.distance, cam.azimuth, cam.elevation = 8.5, 75.0, -13.0  # right side, a little from behind
        else:
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.distance, cam.azimuth, cam.elevation = 9.0, 35.0, -17.0
        self.cam = cam
        self.azimuth0 = float(cam.azimuth)

    def update(self, data: mujoco.MjData, t_video_s: float) -> int | mujoco.MjvCamera:
        """The camera argument of `Renderer.update_scene` for this frame (data after mj_forward)."""
        if self.name == "orbit":
            cam = self.cam
            if self.body >= 0:
                cam.lookat[:] = data.subtree_com[self.body]
                cam.lookat[2] -= 0.25
            cam.azimuth = (self.azimuth0 + 360.0 * t_video_s / ORBIT_PERIOD_S) % 360.0
        return self.cam


class SceneRenderer:
    """Renders qpos snapshots of a compiled scene from one camera at one size and quality.

    The model's off-screen buffer is shrunk to the frame size and its anti-aliasing/shadow map set
    from the preset before the context is made (so pass a model compiled for rendering only).
    """

    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int,
                 quality: QualityPreset | str = "draft") -> None:
        """Make the OpenGL context and the scene.

        Raises:
            TwinInputError: unknown camera, frame larger than the scene's off-screen buffer, or no
                OpenGL context.
        """
        preset = QUALITY_PRESETS[quality] if isinstance(quality, str) else quality
        check_size(model, width, height)
        self.rig = _CameraRig(model, camera)
        self.model = model
        self.width, self.height = int(width), int(height)
        self.preset = preset
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        model.vis.quality.offsamples = preset.offsamples
        model.vis.quality.shadowsize = preset.shadowsize_px
        self.data = mujoco.MjData(model)
        self.renderer = _open_renderer(model, self.width, self.height)
        flags = self.renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = preset.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = preset.reflections

    def render(self, qpos: np.ndarray, t_video_s: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
        """Render one frame (height x width x 3 uint8) of the state qpos at video time t_video_s."""
        d = self.data
        d.qpos[:] = qpos
        mujoco.mj_forward(self.model, d)
        self.renderer.update_scene(d, camera=self.rig.update(d, t_video_s))
        return self.renderer.render(out=out)

    def close(self) -> None:
        """Free the OpenGL context."""
        self.renderer.close()

    def __enter__(self) -> SceneRenderer:  # noqa: D105
        return self

    def __exit__(self, *exc: object) -> None:  # noqa: D105
        self.close()


def check_size(model: mujoco.MjModel, width: int, height: int) -> None:
    """Raise a TwinInputError unless width x height fits the scene's off-screen buffer and is even."""
    check_frame_size(width, height, int(model.vis.global_.offwidth), int(model.vis.global_.offheight))


def check_frame_size(width: int, height: int, buffer_w: int, buffer_h: int) -> None:
    """Raise a TwinInputError unless width x height fits a buffer_w x buffer_h off-screen buffer and is even."""
    if width > buffer_w or height > buffer_h:
        raise TwinInputError(f"{param('size')} {width}x{height} is larger than the scene's off-screen buffer "
                             f"{buffer_w}x{buffer_h} (<visual><global offwidth=... offheight=.../>)")
    if width < 16 or height < 16 or width % 2 or height % 2:
        raise TwinInputError(f"{param('size')} {width}x{height}: width and height must be even and at least 16 "
                             "(H.264 with yuv420p)")


SPIN_MODES = ("realtime", "cycle")


def check_spin(spin: str) -> None:
    """Raise a TwinInputError unless `spin` is one of `SPIN_MODES`."""
    if spin not in SPIN_MODES:
        raise TwinInputError(f"{param('spin')} must be 'realtime' or 'cycle', got {spin!r}")


def _spin_joints(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the hinge joints (wheels, rollers, shafts)."""
    hinge = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    return np.asarray(model.jnt_qposadr[hinge], dtype=int)


def display_qpos(model: mujoco.MjModel, qpos: np.ndarray, speedup: float, spin: str = "realtime") -> np.ndarray:
    """The positions a video shows: with spin "realtime" and speedup > 1 the hinge angles are
    divided by the speedup (from qpos0), so spinning parts turn at their real speed in a
    time-lapse; otherwise (and always for slide joints) qpos itself.

    Args:
        model: the compiled scene.
        qpos: (m, nq) positions at the frame times.
        speedup: seconds of cycle per second of video.
        spin: "realtime" or "cycle".

    Returns:
        (m, nq) positions (a new array when changed).

    Raises:
        TwinInputError: an unknown spin mode.
    """
    check_spin(spin)
    if spin == "cycle" or speedup <= 1.0:
        return qpos
    out = np.array(qpos, dtype=float, copy=True)
    adr = _spin_joints(model)
    q0 = np.asarray(model.qpos0, dtype=float)[adr]
    out[:, adr] = q0 + (out[:, adr] - q0) / speedup
    return out
