"""Headless Chromium driven over the DevTools protocol: screenshots of viewer exports.

Used by :func:`ikkt.viewer.render.render_png` (mesh figures) and by the browser test. No browser
automation package is needed: Chromium is started with ``--remote-debugging-port=0`` (it
listens on 127.0.0.1 and writes the port into ``DevToolsActivePort`` in its fresh profile
folder) and driven through one WebSocket with the ``websockets`` package, which the viewer
extra brings (viser depends on it). Software WebGL (SwiftShader) is used, so no GPU is needed.
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

from ikkt.errors import IkktError

#: where Debian's ``chromium`` package puts the browser
CHROMIUM = "/usr/bin/chromium"
#: a page that stays blank (one colour) this long [s] is taken as rendered: an empty scene
BLANK_WAIT = 5.0
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--no-default-browser-check",
    "--mute-audio",
)
# Mantine's notification ("software WebGL rendering detected") would cover part of the picture
HIDE_NOTIFICATIONS = (
    "document.head.insertAdjacentHTML('beforeend', "
    "'<style>.mantine-Notifications-root{display:none !important}</style>')"
)


CHROMIUM_MISSING = (
    "rendering needs Chromium: apt-get install chromium (Debian/Ubuntu), or set IKKT_CHROMIUM "
    "to a Chromium or Chrome executable"
)


def find_chromium() -> str | None:
    """The Chromium executable: ``$IKKT_CHROMIUM``, /usr/bin/chromium, or one on the PATH."""
    env = os.environ.get("IKKT_CHROMIUM")
    if env:
        return env if Path(env).exists() else None
    if Path(CHROMIUM).exists():
        return CHROMIUM
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """One headless Chromium with one page, driven over the DevTools protocol.

    Use it as a context manager (``with Browser() as b:``) or call :meth:`close`.

    Args:
        width, height: page size [px].
        timeout: seconds to wait for Chromium to start.

    Attributes:
        requests: URLs of every network request the page made (``Network.requestWillBeSent``).

    Raises:
        IkktError: no Chromium found (the message says how to install it), or it did not start.
    """

    def __init__(self, width: int = 800, height: int = 600, timeout: float = 30.0) -> None:
        from websockets.sync.client import connect

        exe = find_chromium()
        if exe is None:
            raise IkktError(CHROMIUM_MISSING)
        self.profile = tempfile.mkdtemp(prefix="ikkt-chromium-")
        self.proc = subprocess.Popen(
            [exe, *FLAGS, "--remote-debugging-port=0", f"--user-data-dir={self.profile}",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        self.requests: list[str] = []
        try:
            port_file = Path(self.profile) / "DevToolsActivePort"
            deadline = time.monotonic() + timeout
            while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise IkktError(f"{exe} did not start its DevTools endpoint")
                time.sleep(0.05)
            port = port_file.read_text().split()[0]
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                pages = [t for t in json.load(r) if t["type"] == "page"]
            self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        except BaseException:
            self.close()
            raise
        self._ids = itertools.count(1)
        self.call("Network.enable")
        self.call("Page.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=width, height=height, deviceScaleFactor=1, mobile=False,
        )  # fmt: skip

    def call(self, method: str, timeout: float = 60.0, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result (events are recorded on the way)."""
        i = next(self._ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(deadline - time.monotonic(), 0.1)))
            if msg.get("method") == "Network.requestWillBeSent":
                self.requests.append(msg["params"]["request"]["url"])
            if msg.get("id") == i:
                if "error" in msg:
                    raise IkktError(f"Chromium DevTools {method}: {msg['error']}")
                return dict(msg.get("result", {}))

    def eval(self, expression: str) -> Any:
        """Evaluate JavaScript in the page; the value (JSON-serialisable) is returned."""
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return res.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float = 60.0) -> Any:
        """Poll ``expression`` until it is truthy; return its value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.eval(expression)
            if value:
                return value
            time.sleep(0.1)
        raise IkktError(f"the page never satisfied {expression!r} within {timeout:g} s")

    def screenshot(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB picture of the page."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def stable_screenshot(self, timeout: float = 60.0, pause: float = 0.3) -> np.ndarray:
        """A screenshot once two in a row agree (the scene has finished loading and fading);
        two blank ones in a row only after :data:`BLANK_WAIT` seconds (on a loaded machine
        the page stayed blank for longer than a pause before the scene's meshes came)."""
        prev = self.screenshot()
        start = time.monotonic()
        deadline = start + timeout
        while time.monotonic() < deadline:
            time.sleep(pause)
            img = self.screenshot()
            if _agree(img, prev) and (
                not _agree(img, img[:1, :1]) or (time.monotonic() - start > BLANK_WAIT)
            ):
                return img
            prev = img
        return prev

    def click(self, x: float, y: float) -> None:
        """A real left mouse click at page coordinates ``(x, y)`` [px]."""
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop Chromium (the process this object started) and delete its profile."""
        ws = getattr(self, "ws", None)
        if ws is not None:
            ws.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        shutil.rmtree(self.profile, ignore_errors=True)


def _agree(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the pictures ``a`` and ``b`` (or ``a`` and one colour ``b``) differ on
    almost no pixels."""
    return bool((np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 8).mean() < 2e-4)
