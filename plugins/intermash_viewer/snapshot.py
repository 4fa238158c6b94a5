"""Screenshots of a viewer page with headless Chromium (``intermash view ... --screenshot FILE.png``, tests).

Chromium is driven through its DevTools protocol over a websocket (``websockets``, which viser needs
anyway): no Selenium, no Playwright, no browser download. WebGL runs on SwiftShader (a CPU renderer), so no GPU
is needed; background networking is off so nothing tries to reach the network.
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["find_chromium", "chromium_flags", "screenshot", "is_blank", "CHROMIUM_NAMES"]

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")

# viser's notices (software WebGL, connection) sit over the scene; hidden in screenshots
_HIDE_NOTICES = (
    "(()=>{if(document.getElementById('imv-hide'))return 1;const s=document.createElement('style');"
    "s.id='imv-hide';s.textContent='.mantine-Notifications-root{display:none!important}';"
    "document.head.appendChild(s);return 1})()"
)


def find_chromium() -> str | None:
    """``$INTERMASH_CHROMIUM``, else the first of :data:`CHROMIUM_NAMES` on ``PATH``, else ``None``."""
    env = os.environ.get("INTERMASH_CHROMIUM")
    if env:
        return env if Path(env).exists() or shutil.which(env) else None
    for name in CHROMIUM_NAMES:
        p = shutil.which(name)
        if p:
            return p
    return None


def chromium_flags(user_data_dir: str, size: tuple[int, int]) -> list[str]:
    """Headless, sandbox-less, offline Chromium with SwiftShader WebGL."""
    return [
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--user-data-dir={user_data_dir}",
        "--remote-debugging-port=0",
        f"--window-size={size[0]},{size[1]}",
    ]


def is_blank(img: np.ndarray, fraction: float = 0.01) -> bool:
    """True when fewer than ``fraction`` of the pixels differ from the most common colour."""
    flat = img.reshape(-1, img.shape[-1])[:, :3].astype(np.int32)
    key = (flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]
    vals, counts = np.unique(key, return_counts=True)
    return 1.0 - counts.max() / len(key) < fraction


def _decode_png(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


class _Cdp:
    def __init__(self, ws_url: str):
        from websockets.sync.client import connect

        self.ws = connect(ws_url, max_size=None, open_timeout=20)
        self.id = 0

    def call(self, method: str, timeout: float = 60.0, **params):
        self.id += 1
        self.ws.send(json.dumps({"id": self.id, "method": method, "params": params}))
        end = time.monotonic() + timeout
        while True:
            msg = json.loads(self.ws.recv(timeout=max(0.1, end - time.monotonic())))
            if msg.get("id") == self.id:
                if "error" in msg:
                    raise RuntimeError(f"chromium {method}: {msg['error'].get('message')}")
                return msg.get("result", {})

    def close(self):
        try:
            self.ws.close()
        except Exception:  # pragma: no cover - best effort
            pass


def _devtools_port(proc, udd: str, log, exe: str) -> str:
    """The DevTools port Chromium writes into its profile folder once it listens (30 s at most)."""
    from intermash_core.errors import IntermashError

    port_file = Path(udd) / "DevToolsActivePort"
    t0 = time.monotonic()
    while True:
        if port_file.is_file():
            lines = port_file.read_text().split()
            if len(lines) >= 2:
                return lines[0]
        if proc.poll() is not None or time.monotonic() - t0 > 30:
            log.flush()
            tail = Path(log.name).read_text()[-800:]
            raise IntermashError(f"chromium did not start ({exe}); its log ends: {tail}")
        time.sleep(0.05)


def _capture_when_ready(cdp, ready, min_wait: float, timeout: float) -> np.ndarray:
    """Capture about once a second until ``ready(image)`` (default: not blank and as the previous capture)
    after ``min_wait`` seconds, or ``timeout``; returns the last capture (H, W, 3) uint8."""
    start = time.monotonic()
    prev = img = None
    while True:
        time.sleep(0.8)
        try:
            cdp.call("Runtime.evaluate", expression=_HIDE_NOTICES, timeout=30)
        except RuntimeError:
            pass  # the document is still loading
        data = cdp.call("Page.captureScreenshot", format="png", timeout=60)["data"]
        img = _decode_png(base64.b64decode(data))
        waited = time.monotonic() - start
        if waited >= min_wait:
            ok = (
                ready(img)
                if ready is not None
                else (not is_blank(img) and prev is not None and np.array_equal(prev, img))
            )
            if ok or waited > timeout:
                return img
        prev = img


def screenshot(
    url: str,
    out: str | Path | None = None,
    size: tuple[int, int] = (1280, 800),
    timeout: float = 45.0,
    ready: Callable[[np.ndarray], bool] | None = None,
    min_wait: float = 2.0,
    chromium: str | None = None,
) -> np.ndarray:
    """Open ``url`` in headless Chromium and return a screenshot (H, W, 3) uint8 once the page is ready.

    Ready: ``ready(image)`` is true (default: the image is not blank and equals the previous one, i.e. the
    scene has arrived and stopped changing), polled about once a second after ``min_wait`` seconds; at
    ``timeout`` the last image is returned as it is. ``out``: also write it as PNG.

    Raises
    ------
    MissingDependencyError
        No Chromium was found (``$INTERMASH_CHROMIUM`` or ``chromium`` on ``PATH``).
    """
    from intermash_core.errors import MissingDependencyError

    exe = chromium or find_chromium()
    if exe is None:
        raise MissingDependencyError(
            "screenshots need Chromium (apt-get install chromium, or set INTERMASH_CHROMIUM to its path)"
        )
    udd = tempfile.mkdtemp(prefix="intermash-chromium-")
    log = open(os.path.join(udd, "chromium.log"), "w")
    env = {
        **os.environ,
        "TMPDIR": udd,
    }  # chromium's own temporary folders go (and are removed) with the profile
    proc = subprocess.Popen(
        [exe, *chromium_flags(udd, size), url], stdout=subprocess.DEVNULL, stderr=log, env=env
    )
    cdp = None
    try:
        port = _devtools_port(proc, udd, log, exe)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [t for t in json.load(r) if t.get("type") == "page"]
        cdp = _Cdp(pages[0]["webSocketDebuggerUrl"])
        cdp.call(
            "Emulation.setDeviceMetricsOverride",
            width=size[0],
            height=size[1],
            deviceScaleFactor=1,
            mobile=False,
        )
        img = _capture_when_ready(cdp, ready, min_wait, timeout)
        if out is not None:
            from PIL import Image

            out = Path(out)
            out.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(img).save(out, optimize=True)
        return img
    finally:
        if cdp is not None:
            cdp.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
            proc.wait(5)
        log.close()
        shutil.rmtree(udd, ignore_errors=True)
