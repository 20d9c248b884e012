"""Benchmark: the app's latency for a continuous hold, through the JSON API and through the page in Chromium.

1. The JSON API: ``POST /api/solve`` at ``--positions`` distinct wrist positions along a drag
   (a new request after each answer), the median wall time per request on a warm server.
2. The page: headless Chromium (Selenium, Debian's chromium-driver) moves the box along the same
   positions with ``fpSetWrist`` (what a drag does on each pointer move) and waits for each answer;
   the page records, per answer, the time from the input event to the end of the redraw of the side
   view and the answer panel (``window.fp.latencies``). The median over the positions, and over
   ``--repeats`` drags; and the time of the 3D view of each drag's last position (requested once the drag
   pauses: the scene's server build, its replay, the first WebGL frame on SwiftShader, software rendering).
3. A reach map (180 wrist positions) in its worker process: cells per second.

Usage: python scripts/bench_app.py [--positions N] [--repeats N]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import chromium_driver, machine, wait_page  # noqa: E402

import httpx  # noqa: E402

from fatigue_posture.app import AppServer  # noqa: E402


def _drag(n: int, k: int) -> list[tuple[float, float]]:
    """A drag of the box: ``n`` wrist positions (m) on a small arc, shifted per repeat ``k`` (no two alike)."""
    s = 0.001 * (k % 20)
    return [(0.32 + 0.2 * i / n + s, 0.95 + 0.12 * (i / n) ** 2 + s) for i in range(n)]


#: one drag in the page: each step sent once the previous answer is shown; then the 3D view of the last one
_DRAG_JS = """
var steps = arguments[0], done = arguments[arguments.length - 1], k = 0;
function step() {
  if (k === steps.length) {
    var last = window.fp.shown;
    window.fpEndDrag();
    (function wait3d() {
      if (window.fp.scene3d && window.fp.scene3d.shown === last) done(true); else setTimeout(wait3d, 5);
    })();
    return;
  }
  var seq = window.fpSetWrist(steps[k][0], steps[k][1], true);
  k += 1;
  (function wait() {
    if (window.fp.shown >= seq && window.fp.state === "idle") step(); else setTimeout(wait, 1);
  })();
}
step();
"""


def _page(url: str, positions: int, repeats: int) -> tuple[list[float], list[float]]:
    d = chromium_driver()
    try:
        d.get(url + "/")
        wait_page(d, "window.fp && window.fp.shown >= 1 && window.fp.state === 'idle'")
        medians, scenes = [], []
        d.set_script_timeout(600)
        for k in range(repeats):
            start = d.execute_script("return window.fp.latencies.length;")
            # the whole drag runs inside the page (no WebDriver round trip between the steps to load the machine)
            d.execute_async_script(_DRAG_JS, [list(p) for p in _drag(positions, k + 1)])
            scenes.append(d.execute_script("return window.fp.scene3d.ms;"))
            lat = d.execute_script("return window.fp.latencies;")[start:]
            medians.append(statistics.median(lat))
        return medians, scenes
    finally:
        d.quit()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--positions", type=int, default=40, help="wrist positions per drag (default 40)")
    parser.add_argument("--repeats", type=int, default=3, help="drags (default 3)")
    args = parser.parse_args(argv)
    print(f"machine: {machine()}")
    with AppServer() as server, httpx.Client(base_url=server.url, timeout=120) as c:
        c.post("/api/solve", json={"box_mass_kg": 20, "wrist": [0.4, 1.0]})  # builds the NLP (once per server)
        api = []
        for k in range(args.repeats):
            times = []
            for z, y in _drag(args.positions, 10 + k):
                t0 = time.perf_counter()
                r = c.post("/api/solve", json={"box_mass_kg": 20, "wrist": [z, y]})
                times.append(time.perf_counter() - t0)
                assert r.status_code == 200 and r.json()["success"], r.text[:300]
            api.append(1000 * statistics.median(times))
        print(f"POST /api/solve (continuous hold, 20 kg), median of {args.positions} drag positions: "
              f"{statistics.median(api):.1f} ms (per drag: {', '.join(f'{m:.1f}' for m in api)})")
        page, scenes = _page(server.url, args.positions, args.repeats)
        print(f"page: box moved -> re-solved and redrawn, median of {args.positions} positions: {statistics.median(page):.1f} ms"
              f" (per drag: {', '.join(f'{m:.1f}' for m in page)})")
        print(f"page: the 3D view of the drag's last position, from its request to its first frame drawn: "
              f"{statistics.median(scenes):.0f} ms (per drag: {', '.join(f'{m:.0f}' for m in scenes)})")
        t0 = time.perf_counter()
        job = c.post("/api/reach-map", json={"box_mass_kg": 20}).json()
        while (j := c.get(f"/api/jobs/{job['job']}").json())["state"] == "running":
            time.sleep(0.1)
        dt = time.perf_counter() - t0
        print(f"reach map: {j['done']} wrist positions in {dt:.1f} s ({j['done'] / dt:.1f} per s, worker process start included)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
