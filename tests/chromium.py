"""Headless Chromium driven over the DevTools protocol: open a page, take screenshots.

Debian's ``chromium`` renders WebGL in software (SwiftShader). The tests of ``jpseg view`` and
``examples/previews/make_view_png.py`` use it; ``.ci/run`` installs it where it is missing.
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
)


def chromium() -> str | None:
    """The Chromium executable, None where there is none."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium with one page (``width`` x ``height``); use as a context manager."""

    def __init__(self, width: int = 1280, height: int = 800, timeout: float = 60.0) -> None:
        from websockets.sync.client import connect

        self._profile = Path(tempfile.mkdtemp(prefix="chromium-profile-"))
        self.process = subprocess.Popen(
            [
                chromium(),
                *FLAGS,
                f"--user-data-dir={self._profile}",
                f"--window-size={width},{height}",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # (its helpers share the group, so close() can end them all)
        )
        active = self._profile / "DevToolsActivePort"  # (the port it chose, first line)
        deadline = time.monotonic() + timeout
        while not (active.is_file() and active.read_text().count("\n") >= 1):
            if self.process.poll() is not None:
                raise RuntimeError(f"chromium exited with {self.process.returncode}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"chromium did not start in {timeout:g} s")
            time.sleep(0.1)
        port = active.read_text().split()[0]
        pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=timeout))
        page = next(p for p in pages if p["type"] == "page")
        self._socket = connect(page["webSocketDebuggerUrl"], max_size=2**28, open_timeout=timeout)
        self._ids = itertools.count(1)
        self._events = []
        self._call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )

    def _call(self, method: str, **params) -> dict:
        number = next(self._ids)
        self._socket.send(json.dumps({"id": number, "method": method, "params": params}))
        while True:
            reply = json.loads(self._socket.recv(timeout=120))
            if reply.get("method"):
                self._events.append(reply["method"])
            if reply.get("id") == number:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]

    def open(self, url: str, timeout: float = 60.0) -> None:
        """Load ``url`` and wait for its load event."""
        self._events: list[str] = []
        self._call("Page.enable")
        self._call("Page.navigate", url=url)
        deadline = time.monotonic() + timeout
        while "Page.loadEventFired" not in self._events:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{url} did not load in {timeout:g} s")
            reply = json.loads(self._socket.recv(timeout=timeout))
            if reply.get("method"):
                self._events.append(reply["method"])

    def evaluate(self, expression: str) -> object:
        """The value of a JavaScript expression in the page."""
        reply = self._call("Runtime.evaluate", expression=expression, returnByValue=True)
        return reply["result"].get("value")

    def screenshot(self) -> np.ndarray:
        """The page as RGB (H, W, 3) uint8."""
        png = base64.b64decode(self._call("Page.captureScreenshot", format="png")["data"])
        return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].copy()

    def settled(
        self, unlike: np.ndarray | None = None, timeout: float = 60.0, pause: float = 1.0
    ) -> np.ndarray:
        """A screenshot once two taken ``pause`` seconds apart are the same (the page has stopped
        loading and fading in) and differ from ``unlike`` (the page before a change)."""
        last = self.screenshot()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            time.sleep(pause)
            shot = self.screenshot()
            if np.array_equal(shot, last) and (unlike is None or not np.array_equal(shot, unlike)):
                return shot
            last = shot
        raise TimeoutError(
            f"the page did not settle{' into a change' if unlike is not None else ''} in {timeout:g} s"
        )

    def close(self) -> None:
        """End Chromium and every helper process it started, then remove its profile.

        The helpers (renderer, GPU, crash handler) can outlive the browser process for a moment
        and go on writing into the profile, so the whole process group is killed first and the
        removal retried until nothing writes any more."""
        self._socket.close()
        self._signal(signal.SIGTERM)
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            pass
        self._signal(signal.SIGKILL)
        self.process.wait()
        deadline = time.monotonic() + 10
        while True:
            try:
                shutil.rmtree(self._profile)
                break
            except FileNotFoundError:
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def _signal(self, number: int) -> None:
        try:
            os.killpg(self.process.pid, number)
        except ProcessLookupError:
            pass

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
