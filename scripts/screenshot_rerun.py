"""Screenshot the rerun web viewer on a saved recording, headless (for the README).

Usage: python scripts/screenshot_rerun.py RUN.rrd OUT.png [--wait 40] [--size 1800x1100]
       [--at 0.13] (move the time cursor to that fraction of the time bar by a click on it;
       the viewer opens at the end of the recording otherwise)

Serves the recording with ``rerun RUN.rrd --serve-web``, opens the web viewer in headless
Chromium (SwiftShader WebGL) over the DevTools protocol, waits for it to draw, and saves a
PNG. Needs ``chromium`` and the ``websocket-client`` package (not a tiltcli dependency).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import signal
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_http(url: str, timeout_s: float) -> str:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read().decode()
        except OSError:
            time.sleep(0.3)
    raise TimeoutError(url)


def main() -> None:
    import websocket  # type: ignore[import-not-found]

    ap = argparse.ArgumentParser()
    ap.add_argument("rrd", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--wait", type=float, default=40.0)
    ap.add_argument("--size", default="1800x1100")
    ap.add_argument("--at", type=float, default=None, help="time cursor, fraction of the bar")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    web, grpc, debug = _free_port(), _free_port(), _free_port()
    viewer = subprocess.Popen(
        ["rerun", str(args.rrd), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the `rerun` launcher starts the viewer as a child
    )
    profile = tempfile.mkdtemp()
    browser = subprocess.Popen(
        [
            "chromium",
            "--headless=new",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist",
            f"--window-size={width},{height}",
            f"--remote-debugging-port={debug}",
            "--remote-allow-origins=*",
            f"--user-data-dir={profile}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        _wait_http(f"http://127.0.0.1:{web}/", 30)
        targets = json.loads(_wait_http(f"http://127.0.0.1:{debug}/json", 30))
        page = next(t for t in targets if t.get("type") == "page")
        ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=120)
        ids = iter(range(1, 1000))

        def call(method: str, **params: object) -> dict:
            n = next(ids)
            ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(ws.recv())
                if msg.get("id") == n:
                    return msg

        call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        url = f"http://127.0.0.1:{web}/?renderer=webgl&url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        call("Page.navigate", url=url)
        time.sleep(args.wait)
        if args.at is not None:  # the time bar spans x 16.3 % .. 88.4 %, 13 px above the bottom
            x = width * (0.163 + args.at * (0.884 - 0.163))
            for kind in ("mousePressed", "mouseReleased"):
                call(
                    "Input.dispatchMouseEvent",
                    type=kind,
                    x=x,
                    y=height - 14,
                    button="left",
                    clickCount=1,
                )
            time.sleep(3.0)
        shot = call("Page.captureScreenshot", format="png")
        args.out.write_bytes(base64.b64decode(shot["result"]["data"]))
        print(f"wrote {args.out}")
    finally:  # the whole process groups: a killed launcher leaves its viewer serving
        for proc in (browser, viewer):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)


if __name__ == "__main__":
    main()
