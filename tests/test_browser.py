"""Exported pages in a real headless Chromium: robot and trail drawn, no JavaScript errors.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``,
stdlib only): console errors and uncaught exceptions are collected as events, and every
network request is seen, so the test also proves the page fetches nothing but ``data:``
and its own ``file://`` URL. WebGL runs on SwiftShader (software), no GPU needed.

Outside CI the tests skip, with the reason, when Chromium is absent; with CI=true they fail.
"""

import base64
import fcntl
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from symmo.io.result_file import load_result_file, save_result_file
from symmo.model.robot import Robot
from viz.meshcat_html import render_html
from viz.static_scene import static_visualizer

URDF = (Path(__file__).parent / "data" / "primitive_arm.urdf").read_text()
WIDTH, HEIGHT = 800, 600
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-extensions",
    "--mute-audio",
    f"--window-size={WIDTH},{HEIGHT}",
    "--remote-debugging-pipe",
]
#: The trail colour (first of viz.meshcat_html.TRAIL_COLORS), magenta.
TRAIL_RGB = (255, 0, 255)


def chromium_path():
    found = os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail("Chromium is required in CI (apt-get install -y chromium) but was not found on PATH.")
    pytest.skip("Chromium not found (apt-get install chromium, or set CHROMIUM=/path/to/chromium)")


class DevTools:
    """A minimal DevTools-protocol client over Chromium's pipe (fd 3 in, fd 4 out, NUL-framed JSON)."""

    def __init__(self, binary, user_data_dir):
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()

        def child_fds():
            # Chromium reads commands on fd 3 and writes replies on fd 4. Copy both ends
            # out of the way first, so that neither dup2 clobbers the other.
            high_r = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
            high_w = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
            os.dup2(high_r, 3)
            os.dup2(high_w, 4)

        # 3 and 4 are kept open by listing them (subprocess closes other fds after preexec_fn).
        self.proc = subprocess.Popen(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}", "about:blank"],
            pass_fds=(3, 4),
            preexec_fn=child_fds,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0
        self.events = []

    def _read_message(self):
        while b"\0" not in self._buffer:
            chunk = os.read(self._from_chrome, 1 << 16)
            if not chunk:
                raise RuntimeError("Chromium closed the DevTools pipe")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method, session=None, **params):
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._read_message()
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def close(self):
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)


def load_and_screenshot(binary, page: Path, tmp_path, settle_s=1.5, timeout_s=30.0):
    """Open page (a file:// URL), wait for meshcat's scene, return (RGB array, errors, request URLs)."""
    tools = DevTools(binary, tmp_path / f"profile-{page.stem}")
    try:
        target = tools.call("Target.createTarget", url="about:blank")["targetId"]
        session = tools.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            tools.call(f"{domain}.enable", session)
        tools.call(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )
        tools.call("Page.navigate", session, url=page.as_uri())
        deadline = time.monotonic() + timeout_s
        ready = "typeof viewer !== 'undefined' && document.readyState === 'complete'"
        while not tools.call("Runtime.evaluate", session, expression=ready)["result"].get("value"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"meshcat viewer of {page} not ready after {timeout_s} s")
            time.sleep(0.1)
        time.sleep(settle_s)  # data: fetches resolve and the viewer renders
        shot = tools.call("Page.captureScreenshot", session, format="png")["data"]
    finally:
        tools.close()
    image = np.asarray(Image.open(io.BytesIO(base64.b64decode(shot))).convert("RGB")).astype(int)
    events = [e for e in tools.events if e.get("sessionId")]
    errors = [e["params"]["exceptionDetails"] for e in events if e["method"] == "Runtime.exceptionThrown"]
    errors += [
        e["params"]
        for e in events
        if e["method"] == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert")
    ]
    errors += [
        e["params"]["entry"]
        for e in events
        if e["method"] == "Log.entryAdded" and e["params"]["entry"]["level"] == "error"
    ]
    requests = [e["params"]["request"]["url"] for e in events if e["method"] == "Network.requestWillBeSent"]
    return image, errors, requests


def sin_result(tmp_path, robot, steps=40, dt=0.05):
    t = np.arange(steps + 2) * dt
    q = 0.4 * np.sin(2 * np.pi * t[:, None] / (steps * dt) + np.arange(robot.nq))
    path = save_result_file(tmp_path / "r.npz", q=q, dt=dt, urdf=robot.urdf_text, spec={"scene": []})
    return load_result_file(path)


@pytest.fixture(scope="module")
def screenshots(tmp_path_factory):
    binary = chromium_path()
    tmp_path = tmp_path_factory.mktemp("browser")
    robot = Robot.from_urdf_string(URDF)
    page = render_html(sin_result(tmp_path, robot), tmp_path / "motion.html")
    empty = tmp_path / "empty.html"
    empty.write_text(static_visualizer().static_html())
    start = time.monotonic()
    motion = load_and_screenshot(binary, page, tmp_path)
    blank = load_and_screenshot(binary, empty, tmp_path)
    elapsed = time.monotonic() - start
    Image.fromarray(motion[0].astype(np.uint8)).save(tmp_path / "motion.png")
    return {"motion": motion, "empty": blank, "page": page, "elapsed": elapsed}


def test_no_javascript_errors(screenshots):
    for name in ("motion", "empty"):
        _, errors, _ = screenshots[name]
        assert errors == [], f"{name} page logged errors: {errors}"


def test_page_requests_nothing_from_the_network(screenshots):
    _, _, requests = screenshots["motion"]
    assert requests, "the DevTools Network domain saw no request at all; the check would be vacuous"
    schemes = {url.split(":", 1)[0] for url in requests}
    assert schemes <= {"file", "data"}, [u for u in requests if not u.startswith(("file:", "data:"))]
    assert screenshots["page"].as_uri() in requests


def test_robot_and_trail_are_drawn(screenshots):
    motion, empty = screenshots["motion"][0], screenshots["empty"][0]
    assert motion.shape == empty.shape == (HEIGHT, WIDTH, 3)
    changed = np.abs(motion - empty).sum(axis=2) > 30
    # The robot and its trail cover a few percent of the window at least.
    assert changed.mean() > 0.01, f"only {changed.mean():.4f} of the pixels differ from the empty scene"
    trail = (np.abs(motion - np.array(TRAIL_RGB)).sum(axis=2) < 60) & changed
    assert trail.sum() > 50, f"{trail.sum()} magenta trail pixels"
    # The robot: orange links (URDF material 1.0 0.5 0.0, shaded) somewhere in the middle of the view.
    r, g, b = motion[..., 0], motion[..., 1], motion[..., 2]
    orange = (r > 120) & (g > 0.25 * r) & (g < 0.75 * r) & (b < 0.35 * r) & changed
    assert orange.sum() > 500, f"{orange.sum()} orange robot pixels"
    rows, cols = np.nonzero(orange)
    assert 0.15 * WIDTH < cols.mean() < 0.85 * WIDTH and 0.1 * HEIGHT < rows.mean() < 0.9 * HEIGHT


def test_empty_scene_differs_from_nothing_rendered(screenshots):
    # WebGL really ran: meshcat's gradient background is not a flat colour.
    empty = screenshots["empty"][0]
    assert empty[5, WIDTH // 2].sum() != empty[HEIGHT - 5, WIDTH // 2].sum()


def test_browser_round_trip_is_fast(screenshots):
    assert screenshots["elapsed"] < 60.0
