"""`twin view`: bad input is one line and exit 2 before anything listens; the server streams the run's own
states, stops cleanly on SIGTERM (143) and SIGINT (130) with nothing left listening, survives a browser that
goes away; and a real headless Chromium draws the scene and the panels (skipped, with the reason, where no
browser can start)."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from tests.integration.viewruns import make_run, short_cycle_csv
from twin.cli import main
from twin.render.frames import interpolate_qpos

pytestmark = pytest.mark.slow

AT_S = 12.0  # the chosen second: on the ramp, where the van is behind the trace


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:  # noqa: ANN001
    d = tmp_path_factory.mktemp("view")
    return make_run(d / "run", str(short_cycle_csv(d / "ramp.csv")))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


# ------------------------------------------------------------------------------------------ bad input


def test_busy_port_is_one_line_exit_2(run_dir, capsys):  # noqa: ANN001
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", "--run", str(run_dir), "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"port {port}" in err[0] and "in use" in err[0]


@pytest.mark.parametrize("host", ["203.0.113.7", "no-such-host.invalid"])
def test_an_address_of_no_interface_here_is_refused(run_dir, host, capsys):  # noqa: ANN001
    assert main(["view", "--run", str(run_dir), "--host", host, "--port", str(_free_port())]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and host in err[0]


def test_run_folders_it_cannot_show(run_dir, tmp_path, capsys):  # noqa: ANN001
    no_traj = tmp_path / "no_traj"
    shutil.copytree(run_dir, no_traj)
    (no_traj / "trajectory.npz").unlink()
    assert main(["view", "--run", str(no_traj)]) == 2
    assert "trajectory.npz" in capsys.readouterr().err
    back = tmp_path / "back"
    assert main(["run", "--model", "backward", "--cycle", "wltc1", "--out", str(back), "--json"]) == 0
    capsys.readouterr()
    assert main(["view", "--run", str(back)]) == 2
    assert "backward" in capsys.readouterr().err
    assert main(["view", "--run", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["view", "--run", str(run_dir), "--cycle", "nedc"]) == 2
    assert "--cycle" in capsys.readouterr().err
    assert main(["view", "--run", str(run_dir), "--at", "99"]) == 2
    assert "outside the run" in capsys.readouterr().err
    assert main(["view"]) == 2
    assert "--cycle" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ the server


class _View:
    """`twin view --run DIR --paused --at AT_S --port 0` in a subprocess; the port from its 'serving' line."""

    def __init__(self, run_dir: Path | None, *args: str, host: str = r"127\.0\.0\.1") -> None:
        source = ["--run", str(run_dir), "--at", str(AT_S), "--paused"] if run_dir is not None else []
        # Studio keeps its window layout in ~/.mujoco.ini: a home of its own gives the default layout and
        # leaves the user's file alone
        self.home = tempfile.mkdtemp(prefix="twin-view-home-")
        self.p = subprocess.Popen([sys.executable, "-m", "twin", "view", *source, "--port", "0", *args],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  env={**os.environ, "HOME": self.home})
        self.lines: list[str] = []
        self.port = 0
        deadline = time.monotonic() + 120.0
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line)
            m = re.search(r"twin view: serving .* on http://" + host + r":(\d+)/", line)
            if m:
                self.port = int(m.group(1))
                break
            if time.monotonic() > deadline:
                break
        if not self.port:
            self.p.kill()
            pytest.fail("twin view did not start:\n" + "".join(self.lines))

    def stop(self, sig: int) -> int:
        self.p.send_signal(sig)
        try:
            out, _ = self.p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.p.kill()
            raise
        self.lines.append(out)
        shutil.rmtree(self.home, ignore_errors=True)
        return self.p.returncode


def _expected_qpos(run_dir: Path, t_s: float) -> np.ndarray:
    """The run's positions at t_s, from trajectory.npz, interpolated here (the replay's rule)."""
    with np.load(run_dir / "trajectory.npz") as z:
        return interpolate_qpos(z["traj_time_s"], z["qpos"], np.array([t_s]))[0]


def _streamed_states(port: int, n: int = 3) -> list[bytes]:
    """n binary /state payloads, received as a spectator browser receives them."""
    from websockets.sync.client import connect

    out = []
    with connect(f"ws://127.0.0.1:{port}/state?sid=twin-test", max_size=None, open_timeout=30) as ws:
        while len(out) < n:
            msg = ws.recv(timeout=30)
            if isinstance(msg, bytes):
                out.append(msg)
    return out


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_streams_the_runs_state_and_stops_cleanly(run_dir, sig, code):  # noqa: ANN001
    v = _View(run_dir)
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{v.port}/", timeout=30) as r:
            assert r.status == 200 and b"<html" in r.read(4096).lower()
        # the state the browsers get holds the run's positions at the chosen second, and its time
        # (the very first payloads may still be those of the empty scene the viewer starts with)
        q = _expected_qpos(run_dir, AT_S).tobytes()
        for payload in _streamed_states(v.port, 6)[-2:]:
            assert q in payload
            assert np.float64(AT_S).tobytes() in payload
    finally:
        rc = v.stop(sig)
    assert rc == code, "".join(v.lines)
    assert not _listening(v.port)
    assert "Traceback" not in "".join(v.lines)


def test_a_browser_that_goes_away_leaves_the_server_running(run_dir):  # noqa: ANN001
    v = _View(run_dir)
    try:
        _streamed_states(v.port, 1)  # connect, then drop the connection
        assert v.p.poll() is None
        assert len(_streamed_states(v.port, 1)) == 1  # a new one is served
    finally:
        rc = v.stop(signal.SIGTERM)
    assert rc == 143 and not _listening(v.port)


def test_live_view_simulates_first_and_another_host_is_warned(tmp_path):  # noqa: ANN001
    """Without --run the cycle is simulated as `twin run` does, then served; --host 0.0.0.0 says it is open."""
    cyc = short_cycle_csv(tmp_path / "ramp.csv")
    v = _View(None, "dyno", "--cycle", str(cyc), "--fr", "4.3", "--host", "0.0.0.0", host=r"0\.0\.0\.0")
    try:
        text = "".join(v.lines)
        assert "warning: serving on 0.0.0.0" in text and "no authentication" in text
        assert "ramp, final ratio 4.3" in text
        assert _listening(v.port)
    finally:
        rc = v.stop(signal.SIGTERM)
    assert rc == 143 and not _listening(v.port)


# ------------------------------------------------------------------------------------------ a real browser


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class _Chromium:
    """Headless Chromium driven over the DevTools protocol (a WebSocket; no driver needed)."""

    def __init__(self, exe: str, width: int, height: int) -> None:
        from websockets.sync.client import connect

        self.profile = tempfile.mkdtemp(prefix="twin-chromium-")
        port = _free_port()
        self.p = subprocess.Popen([exe, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                                   "--enable-unsafe-swiftshader", "--no-first-run", "--no-default-browser-check",
                                   f"--remote-debugging-port={port}", "--remote-debugging-address=127.0.0.1",
                                   f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
                                   "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        tabs = None
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and self.p.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=5) as r:
                    tabs = json.load(r)
                break
            except OSError:
                time.sleep(0.3)
        if not tabs:
            err = self.p.stderr.read().decode(errors="replace")[-300:] if self.p.poll() is not None else ""
            self.close()
            pytest.skip(f"headless Chromium did not start ({exe}): {err.strip() or 'no DevTools endpoint in 60 s'}")
        page = next(t for t in tabs if t.get("type") == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=30)
        self.n = 0

    def call(self, method: str, timeout: float = 60.0, **params: object) -> dict:
        self.n += 1
        self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(deadline - time.monotonic(), 0.1)))
            if msg.get("id") == self.n:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def close(self) -> None:
        if getattr(self, "ws", None) is not None:
            self.ws.close()
        self.p.terminate()
        try:
            self.p.wait(20)
        except subprocess.TimeoutExpired:
            self.p.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def test_chromium_draws_the_scene_and_the_panels(run_dir, tmp_path):  # noqa: ANN001
    """The page in a real headless Chromium (software WebGL): it connects as the controlling browser, loads the
    model, and the screenshot is not a blank canvas: the scene's area and the panels' area both show
    structure. The screenshot goes to tmp (and to docs/view.png with TWIN_UPDATE_SCREENSHOT=1)."""
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium here (apt-get install chromium; .ci/run installs it)")
    width, height = 1024, 640
    browser = _Chromium(exe, width, height)
    v = _View(run_dir)
    try:
        browser.call("Page.enable")
        browser.call("Page.navigate", url=f"http://127.0.0.1:{v.port}/")
        # the page is ready when the viewer reports a controlling browser: it then builds the UI frames
        deadline = time.monotonic() + 240.0
        state = ""
        while time.monotonic() < deadline:
            r = browser.call("Runtime.evaluate", expression="document.title + '|' + "
                             "document.querySelectorAll('canvas').length")
            state = r.get("result", {}).get("value", "")
            if state.endswith("|1") and any("Browser connected" in line for line in v.lines):
                break
            time.sleep(2.0)
        time.sleep(20.0)  # the model bundle (7 MB of textures) is fetched and the scene drawn (software GL)
        shot = browser.call("Page.captureScreenshot", timeout=300.0, format="png")
    finally:
        browser.close()
        rc = v.stop(signal.SIGTERM)
    assert rc == 143
    png = base64.b64decode(shot["data"])
    path = tmp_path / "view.png"
    path.write_bytes(png)
    if os.environ.get("TWIN_UPDATE_SCREENSHOT") == "1":
        (Path(__file__).resolve().parents[2] / "docs" / "view.png").write_bytes(png)
    import imageio.v3 as iio

    img = iio.imread(path)[..., :3].astype(float)
    h, w = img.shape[:2]
    assert (w, h) == (width, img.shape[0]) and h > 0.5 * height
    # the layout of twin.view.server.PANEL_DOCKS: Speed on the left, Motor on the right, Replay and Battery
    # (tabs) below the scene, which sits in the middle
    scene = img[int(0.12 * h):int(0.45 * h), int(0.4 * w):int(0.6 * w)]
    assert scene.std() > 8.0, "the scene's area is flat: nothing drawn"
    assert len(np.unique(scene.reshape(-1, 3), axis=0)) > 100
    for name, area in (("left", img[int(0.15 * h):int(0.85 * h), :int(0.2 * w)]),
                       ("bottom", img[int(0.65 * h):int(0.9 * h), int(0.4 * w):int(0.6 * w)]),
                       ("right", img[int(0.15 * h):int(0.85 * h), int(0.8 * w):])):
        assert area.std() > 8.0, f"the {name} panels' area is flat"
