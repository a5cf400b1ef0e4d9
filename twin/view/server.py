"""Serve a replay in MuJoCo Studio's web viewer (`mujoco.studio`, the `web` graphics mode).

The Studio web viewer runs the ImGui UI headless in this process and streams it, with the scene's state, to
a browser page that renders the scene itself (WebAssembly, WebGL); one port carries the page, the model and
both streams. It has no authentication: whoever reaches the port sees the run and the file paths in its
console. So `serve` binds 127.0.0.1 unless told otherwise (`host`), and the command prints a warning line for
any other address.

Threads: the viewer (Studio's web server and its UI loop) runs in a daemon thread started by
`mujoco.studio.launch_thread`; this module's loop runs in the calling (main) thread, moves the replay clock,
poses the scene and hands the state to the viewer (`ViewerHandle.sync`), about 60 times a second. Ctrl-C
(KeyboardInterrupt) and SIGTERM (which `twin.cli.app` turns into an exception in the main thread) leave the
loop through its ``finally``, which closes the viewer: the listening socket is closed and the thread joined
before the command returns.

Studio's own "address" choice is all interfaces or loopback (``ViewerConfig.private``); a specific address
(`--host 192.168.1.5`) is bound by the subclass `_AddressedWebViewer`, which replaces the address Studio picks
before its constructor binds the socket.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from twin.errors import TwinInputError, param

LOOPBACK = "127.0.0.1"
FRAME_PERIOD_S = 1.0 / 60.0
"""The main loop's period: the replay is posed and synced at about the browser's frame rate."""

_START_TIMEOUT_S = 60.0
PANEL_DOCKS = {"speed": "left", "replay": "bottom", "battery": "bottom", "motor": "right"}
"""Where Studio docks the twin's panels the first time (it then keeps the layout in ~/.mujoco.ini)."""


@dataclass
class ServerInfo:
    """Filled by the viewer thread once the socket is bound (``ready`` is set), or with ``error``."""

    host: str = ""
    port: int | None = None
    ready: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None
    viewer: Any = None


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and 'localhost'."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_listen(host: str, port: int) -> None:
    """Refuse, before anything starts, an address this machine cannot listen on or a port in use.

    Port 0 (the first free port from 8080, Studio's rule) is not checked here.

    Raises:
        TwinInputError: one line naming the address and the reason.
    """
    if not 0 <= port <= 65535:
        raise TwinInputError(f"{param('port')} must be 0..65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, port or None, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise TwinInputError(f"{param('host')} {host!r} is not an address of this machine ({exc.strerror})") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Studio binds: a closed port in TIME_WAIT is free
        sock.bind((addr[0], port))
    except OSError as exc:
        if port and exc.errno in (98, 48, 10048):  # EADDRINUSE (Linux, macOS, Windows)
            raise TwinInputError(f"port {port} on {host} is in use (another viewer?); pick another {param('port')}, or "
                                 f"{param('port')} 0 for the first free one") from None
        raise TwinInputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    finally:
        sock.close()


def _viewer_class(host: str, info: ServerInfo):  # noqa: ANN202 - a WebViewer subclass
    from mujoco.studio import web_viewer

    class _AddressedWebViewer(web_viewer.WebViewer):
        """Studio's WebViewer, bound to `host` (Studio itself picks '::' or 127.0.0.1)."""

        _first = True

        @property
        def _host(self) -> str:  # Studio reads self._host for the bind and the banner
            return self.__dict__.get("_twin_host", host)

        @_host.setter
        def _host(self, value: str) -> None:
            # The constructor assigns twice: its own choice before binding (replaced by `host`), then the
            # address actually bound (kept).
            if type(self)._first:
                type(self)._first = False
                value = host
            self.__dict__["_twin_host"] = value

    return _AddressedWebViewer


def serve(model: Any, pose: Callable[[Any, float], None], clock: Any, plugins: list[Any], *, host: str = LOOPBACK,
          port: int = 0, title: str = "twin view", on_ready: Callable[[ServerInfo], None] | None = None,
          stop: threading.Event | None = None) -> None:
    """Serve `model` in the Studio web viewer until interrupted or the viewer closes.

    Args:
        model: the compiled scene (`mujoco.MjModel`).
        pose: ``pose(data, t_s)`` writes the state at cycle time t_s into `data` (qpos and time).
        clock: the replay clock (`twin.view.replay.ReplayClock`), advanced here by wall time.
        plugins: Studio viewer plugins (the panels).
        host: address to bind.
        port: port; 0 takes the first free one from 8080 (Studio's rule).
        title: the page's title.
        on_ready: called once the socket listens (with the bound address).
        stop: optional event that ends the loop (tests, embedding).

    Raises:
        TwinInputError: the address cannot be bound, or the viewer did not start.
    """
    import mujoco
    from mujoco.studio import launch_thread, viewer_protocol
    from mujoco.studio import app as studio_app

    info = ServerInfo()
    # Studio's own Options (physics stepping: its Pause/Run do not move a replay) and Inspector panels start
    # hidden (Studio's View menu shows them); the twin's panels take their docks
    app_config = studio_app.Config(show_options=False, show_inspector=False, hosted_guis={
        f"twin_{name}": studio_app.HostedGuiConfig(dock=dock) for name, dock in PANEL_DOCKS.items()})
    config = viewer_protocol.ViewerConfig(gfx="web", http_port=int(port), private=is_loopback(host), title=title)
    viewer_cls = _viewer_class(host, info)

    def target(endpoint: Any) -> None:
        try:
            viewer = viewer_cls(config, endpoint, plugins=[studio_app.App(app_config), *plugins])
        except BaseException as exc:
            info.error = exc
            info.ready.set()
            raise
        info.viewer = viewer
        info.host, info.port = str(viewer.host), int(viewer.port)
        info.ready.set()
        viewer_protocol.run_viewer_loop(viewer)

    handle = launch_thread.launch_thread(target, sim_plugins=[])
    try:
        if not info.ready.wait(_START_TIMEOUT_S) or info.error is not None:
            exc = info.error
            raise TwinInputError(f"the web viewer did not start on {host}:{port}: "
                                 f"{_first_line(exc) if exc is not None else 'no answer in 60 s'}")
        data = mujoco.MjData(model)
        pose(data, clock.time_s)
        handle.set_model(model, data=data)
        if on_ready is not None:
            on_ready(info)
        last = time.monotonic()
        while handle.is_running() and not (stop is not None and stop.is_set()):
            now = time.monotonic()
            clock.advance(now - last)
            last = now
            pose(data, clock.time_s)
            handle.sync()
            time.sleep(FRAME_PERIOD_S)
    finally:
        _close(handle)


def _close(handle: Any) -> None:
    """Close the viewer (server socket closed, thread joined); an error of the viewer thread becomes one line."""
    try:
        handle.close()
    except TwinInputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the viewer thread's own failure, re-raised by Studio here
        raise TwinInputError(f"the web viewer stopped: {_first_line(exc)}") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0].strip() if text else type(exc).__name__
