"""Screenshots of exported meshcat pages in a headless Chromium (the browser test and the docs' images).

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``, stdlib
only): console errors and uncaught exceptions are collected as events, and every network
request is seen. WebGL runs on SwiftShader (software), no GPU needed. Debian's ``chromium``
package provides the binary (:func:`chromium_binary`; ``$CHROMIUM`` overrides it).
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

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


def chromium_binary() -> str | None:
    """``$CHROMIUM``, else ``chromium`` or ``chromium-browser`` on PATH, else None."""
    return os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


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
        """Send one DevTools command (to ``session``, a page's, or the browser) and return its result."""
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
        """Close the browser and the pipes."""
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


def load_and_screenshot(binary, page: Path, tmp_path=None, settle_s=1.5, timeout_s=30.0):
    """Open page (a file:// URL), wait for meshcat's scene, return (RGB array, errors, request URLs).

    ``tmp_path``: where Chromium's profile goes (default: a temporary folder, removed after).
    """
    if tmp_path is None:
        with tempfile.TemporaryDirectory() as folder:
            return load_and_screenshot(binary, page, Path(folder), settle_s, timeout_s)
    tools = DevTools(binary, Path(tmp_path) / f"profile-{page.stem}")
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


def save_screenshot(page: Path, png: Path, binary: str | None = None) -> Path:
    """Screenshot ``page`` into ``png`` (written atomically); raise RuntimeError on page errors."""
    from symmo.io.output import write_bytes_atomic

    binary = binary or chromium_binary()
    if binary is None:
        raise RuntimeError("Chromium not found (apt-get install chromium, or set CHROMIUM=/path/to/chromium)")
    image, errors, _ = load_and_screenshot(binary, Path(page))
    if errors:
        raise RuntimeError(f"{page} logged errors in Chromium: {errors}")
    buffer = io.BytesIO()
    Image.fromarray(image.astype(np.uint8)).save(buffer, format="png")
    return write_bytes_atomic(png, buffer.getvalue())
