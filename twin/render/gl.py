from __future__ import annotations

import contextlib
import ctypes
import os
import platform
import sys
import warnings
from dataclasses import dataclass


# ------------------------------------------------------------------------------------------------
# OpenGL backend, chosen before mujoco is imported


@dataclass(frozen=True)
class GLChoice:
    """How this process gets its OpenGL context.

    Attributes:
        backend: the backend rendering uses: "egl", "osmesa", "glfw", ... or "disable" (none found).
        how: "user" (MUJOCO_GL was set), "auto" (chosen by twin.render before mujoco was imported),
            "late" (mujoco was imported first without MUJOCO_GL; renderers swap in `backend`), or
            "default" (not Linux, or a display is present and no headless library works: MuJoCo's
            own choice).
        note: what the probes found (for messages).
    """

    backend: str
    how: str
    note: str


def _probe_egl() -> str | None:
    """None if an EGL device display can be initialised, else the reason (no mujoco involved)."""
    try:
        lib = ctypes.CDLL("libEGL.so.1")
    except OSError as exc:
        return f"libEGL.so.1 cannot be loaded ({exc})"
    try:
        gpa = lib.eglGetProcAddress
        gpa.restype = ctypes.c_void_p
        gpa.argtypes = [ctypes.c_char_p]
        q_addr, d_addr = gpa(b"eglQueryDevicesEXT"), gpa(b"eglGetPlatformDisplayEXT")
        if not q_addr or not d_addr:
            return "EGL has no EGL_EXT_device_enumeration / EGL_EXT_platform_device"
        query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                 ctypes.POINTER(ctypes.c_int))(q_addr)
        get_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)(d_addr)
        devices = (ctypes.c_void_p * 16)()
        count = ctypes.c_int(0)
        if not query(16, devices, ctypes.byref(count)) or count.value == 0:
            return "EGL lists no device"
        lib.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.eglTerminate.argtypes = [ctypes.c_void_p]
        for i in range(count.value):
            display = get_display(0x313F, devices[i], None)  # EGL_PLATFORM_DEVICE_EXT
            if display and lib.eglInitialize(display, None, None):
                lib.eglTerminate(display)
                return None
        return "eglInitialize failed on every EGL device (is libgl1-mesa-dri or a GPU driver installed?)"
    except (AttributeError, OSError, ValueError) as exc:
        return f"EGL probe failed ({exc})"


def _probe_osmesa() -> str | None:
    """None if an OSMesa library loads and has OSMesaCreateContextExt, else the reason."""
    for name in ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"):
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        if hasattr(lib, "OSMesaCreateContextExt"):
            return None
    return "libOSMesa cannot be loaded"


def _choose_gl() -> GLChoice:
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env:
        return GLChoice(env, "user", f"MUJOCO_GL={env} set by the user")
    if platform.system() != "Linux":
        return GLChoice("default", "default", "not Linux: MuJoCo's default backend")
    late = "mujoco" in sys.modules
    egl = _probe_egl()
    osmesa = _probe_osmesa() if egl else None
    if egl is None:
        backend, note = "egl", "EGL device display initialised"
    elif osmesa is None:
        backend, note = "osmesa", f"EGL unusable ({egl}); OSMesa found"
    else:
        backend, note = "disable", f"EGL unusable ({egl}); {osmesa}"
    if late:
        warnings.warn("mujoco was imported before twin.render with MUJOCO_GL unset, so it chose GLFW, which needs a "
                      f"display; twin.render makes its renderers with {backend} instead (set MUJOCO_GL=egl before "
                      "starting Python, or import twin.render first, to avoid this)", RuntimeWarning, stacklevel=3)
        return GLChoice(backend, "late", note)
    if backend == "disable" and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return GLChoice("default", "default", note + "; a display is present: MuJoCo's default (GLFW)")
    os.environ["MUJOCO_GL"] = backend
    return GLChoice(backend, "auto", note)


GL_CHOICE: GLChoice = _choose_gl()
"""The OpenGL decision of this process (made when this module was first imported)."""

import mujoco  # noqa: E402 - after the GL choice
from twin.errors import TwinInputError, first_line as _first_line  # noqa: E402 - after the GL choice
from twin.render.frames import _INSTALL_HINT  # noqa: E402 - after the GL choice



# ------------------------------------------------------------------------------------------------
# OpenGL context


def _headless_context_class():  # noqa: ANN202 - a GLContext class or None
    """The GLContext class of the probed headless backend (used when mujoco chose GLFW first)."""
    try:
        if GL_CHOICE.backend == "egl":
            from mujoco.egl import GLContext
        elif GL_CHOICE.backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            return None
    except Exception as exc:  # noqa: BLE001 - PyOpenGL raises AttributeError/ImportError/RuntimeError
        raise TwinInputError(f"no OpenGL context: the {GL_CHOICE.backend} backend cannot be loaded after mujoco "
                             f"chose GLFW ({_first_line(exc)}); set MUJOCO_GL=egl before starting Python") from None
    return GLContext


@contextlib.contextmanager
def _gl_context_class():
    """While active, `mujoco.Renderer` builds its context with the backend of GL_CHOICE."""
    if GL_CHOICE.how != "late":
        yield
        return
    cls = _headless_context_class()
    if cls is None:
        yield
        return
    from mujoco.rendering.classic import gl_context as glc

    missing = object()
    old = getattr(glc, "GLContext", missing)
    glc.GLContext = cls
    try:
        yield
    finally:
        if old is missing:
            del glc.GLContext
        else:
            glc.GLContext = old


def _no_gl_message(detail: str) -> str:
    return (f"no OpenGL context for off-screen rendering (backend {GL_CHOICE.backend}: {detail}); {_INSTALL_HINT}, "
            "or set MUJOCO_GL to a backend that works here")


def _open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    if GL_CHOICE.backend in ("disable", "disabled", "off", "false", "0"):
        raise TwinInputError(_no_gl_message(GL_CHOICE.note))
    try:
        with _gl_context_class():
            return mujoco.Renderer(model, height=height, width=width)
    except TwinInputError:
        raise
    except Exception as exc:  # noqa: BLE001 - EGL/OSMesa/GLFW failures come as many types
        raise TwinInputError(_no_gl_message(_first_line(exc))) from None


_GL_STATUS: tuple[bool, str] | None = None


def gl_status() -> tuple[bool, str]:
    """Whether an OpenGL context can be made in this process (probed once, then cached).

    Returns:
        (True, "<backend> (<GL_RENDERER>...)") or (False, the one-line reason with what to install).
    """
    global _GL_STATUS
    if _GL_STATUS is None:
        try:
            model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
            renderer = _open_renderer(model, 16, 16)
            try:
                data = mujoco.MjData(model)
                mujoco.mj_forward(model, data)
                renderer.update_scene(data)
                renderer.render()
            finally:
                renderer.close()
            _GL_STATUS = (True, f"{GL_CHOICE.backend} ({GL_CHOICE.how}: {GL_CHOICE.note})")
        except TwinInputError as exc:
            _GL_STATUS = (False, str(exc))
        except Exception as exc:  # noqa: BLE001
            _GL_STATUS = (False, _no_gl_message(_first_line(exc)))
    return _GL_STATUS


def require_gl() -> None:
    """Raise the one-line TwinInputError of `gl_status` when no OpenGL context can be made."""
    ok, message = gl_status()
    if not ok:
        raise TwinInputError(message)

