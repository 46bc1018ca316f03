"""`rove view RUN --web` in a real browser: headless Chromium (the Debian package) loads the page
`rove view` prints, Rerun's web viewer streams the run in, and a screenshot must show the map:

- the map view is drawn (the rviz colours of unknown, free and occupied cells fill a rectangle);
- the robot's scan points (red) lie where the drawn map has walls seen from free space: at least
  80% have a free pixel and a wall or unknown pixel within 5 px. The same points against a map
  mirrored left to right, or moved by 5% of its width, must score clearly (0.25) worse, so the
  check tells a map in its place from a misplaced one.

The page must also not log that the viewer reached its memory limit (it then drops the start of
the run). With SETTLE_SECS, the check waits that long after it first passed, so that a long run has
streamed in whole, then checks that the map is still drawn and reads the console.

Usage: web_view.py ROVE RUN_DIR SCREENSHOT.png [SETTLE_SECS]
The screenshot is kept for a look (CI keeps it in its work folder while it runs).
"""

import base64
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import websocket
from PIL import Image

UNKNOWN = (112, 137, 134)  # rviz's colour of an unknown cell, as the viewer draws it
WAIT_SECS = 180


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Browser:
    """Headless Chromium driven over the DevTools protocol."""

    def __init__(self) -> None:
        self.profile = tempfile.mkdtemp(prefix="rove-chromium-")
        self.proc = subprocess.Popen(
            ["chromium", "--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--window-size=1600,1000", "--remote-debugging-port=0",
             f"--user-data-dir={self.profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.time() + 30
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.time() > deadline or self.proc.poll() is not None:
                raise SystemExit("chromium did not start its DevTools endpoint")
            time.sleep(0.1)
        port = port_file.read_text().split()[0]
        pages = [t for t in json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json"))
                 if t["type"] == "page"]
        self.ws = websocket.create_connection(pages[0]["webSocketDebuggerUrl"], suppress_origin=True)
        self.next_id = 0
        self.console = []  # the page's console messages, as text

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("method") == "Runtime.consoleAPICalled":
                self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                             for a in reply["params"].get("args", [])))
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise SystemExit(f"chromium: {method}: {reply['error']}")
                return reply["result"]

    def screenshot(self, path: Path) -> Image.Image:
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        path.write_bytes(data)
        return Image.open(path).convert("RGB")

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait()


def near(colour, target, tol) -> bool:
    return all(abs(a - b) <= tol for a, b in zip(colour, target))


def analyse(im: Image.Image) -> dict:
    """Finds the map's rectangle and scores the scan points against it."""
    px = im.load()
    w, h = im.size
    unknown = [(x, y) for y in range(0, h, 2) for x in range(0, w, 2) if near(px[x, y], UNKNOWN, 6)]
    if len(unknown) < 500:
        return {"map": False, "why": f"{len(unknown)} unknown-cell pixels"}
    xs = sorted(p[0] for p in unknown)
    ys = sorted(p[1] for p in unknown)
    # The 1st and 99th percentiles bound the map (a few stray pixels elsewhere do not count).
    x0, x1 = xs[len(xs) // 100], xs[-len(xs) // 100 - 1]
    y0, y1 = ys[len(ys) // 100], ys[-len(ys) // 100 - 1]
    kinds = {}
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1):
            r, g, b = px[x, y]
            if r > g + 50 and r > b + 50:
                kinds[(x, y)] = "scan"  # the scan points, red (shaded darker at their rims)
            elif min(r, g, b) > 200 and max(r, g, b) - min(r, g, b) < 25:
                kinds[(x, y)] = "free"
            elif max(r, g, b) < 90:
                kinds[(x, y)] = "wall"
            elif near((r, g, b), UNKNOWN, 12):
                kinds[(x, y)] = "unknown"
    area = (x1 - x0 + 1) * (y1 - y0 + 1)
    share = {k: sum(1 for v in kinds.values() if v == k) / area for k in ("free", "wall", "unknown", "scan")}
    scan = [p for p, k in kinds.items() if k == "scan"]

    def seen_wall_from_free(points, radius=5):
        """The share of points with free space and a wall or unknown space within `radius` px:
        a hit on a wall seen from the free side."""
        good = 0
        for (x, y) in points:
            around = {kinds.get((x + dx, y + dy)) for dx in range(-radius, radius + 1)
                      for dy in range(-radius, radius + 1)}
            good += "free" in around and bool(around & {"wall", "unknown"})
        return good / max(1, len(points))

    # Controls: the same points against a map mirrored left to right, or off by 5% of its width
    # in x or y. (A top-to-bottom mirror is no control here: the office is nearly symmetric so.)
    step = max(1, (x1 - x0) // 20)
    controls = [[(x0 + x1 - x, y) for (x, y) in scan]]
    controls += [[(x + dx, y + dy) for (x, y) in scan] for dx, dy in ((step, 0), (-step, 0), (0, step), (0, -step))]
    return {"map": True, "box": (x0, y0, x1, y1), "share": share, "scan_pixels": len(scan),
            "aligned": seen_wall_from_free(scan), "control": max(seen_wall_from_free(c) for c in controls)}


def good(result: dict) -> bool:
    if not result["map"]:
        return False
    s = result["share"]
    return (s["free"] >= 0.05 and s["unknown"] >= 0.05 and s["wall"] >= 0.002 and result["scan_pixels"] >= 40
            and result["aligned"] >= 0.8 and result["aligned"] >= result["control"] + 0.25)


def main() -> None:
    rove, run_dir, shot = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    settle = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
    web_port, grpc_port = free_port(), free_port()
    server = subprocess.Popen([rove, "view", str(run_dir), "--web", "--port", str(web_port),
                               "--grpc-port", str(grpc_port)],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    browser = None
    try:
        url = server.stdout.readline().strip()
        if not url.startswith("http://127.0.0.1:"):
            raise SystemExit(f"rove view --web printed {url!r}, not the page's URL")
        browser = Browser()
        browser.call("Page.enable")
        browser.call("Runtime.enable")
        browser.call("Page.navigate", url=url)
        started = time.time()
        result = {"map": False, "why": "no screenshot yet"}
        while time.time() - started < WAIT_SECS:
            time.sleep(10)
            result = analyse(browser.screenshot(shot))
            if good(result):
                break
        print(f"{url}: after {time.time() - started:.0f} s: {result}; screenshot {shot}")
        if not good(result):
            raise SystemExit("the web viewer's screenshot does not show the map where the scans hit")
        if settle > 0:
            # Later in a run the scans hit walls with free space on both sides, which they cover
            # on screen: the alignment score is for the first screenshots; this one must still
            # show the map.
            time.sleep(settle)
            result = analyse(browser.screenshot(shot))
            print(f"after {time.time() - started:.0f} s: {result}")
            if not (result["map"] and result["share"]["free"] >= 0.05 and result["share"]["wall"] >= 0.002):
                raise SystemExit("the map is gone from the web viewer's last screenshot")
        full = [m for m in browser.console if "memory limit" in m.lower()]
        print(f"{len(browser.console)} console messages, {len(full)} about the memory limit")
        if full:
            raise SystemExit(f"the web viewer ran out of memory: {full[0]}")
    finally:
        if browser:
            browser.close()
        os.killpg(server.pid, signal.SIGTERM)
        server.wait()


if __name__ == "__main__":
    main()
