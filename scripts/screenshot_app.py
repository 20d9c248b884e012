"""Screenshot of the app for the README (docs/images/app.png): the paper's subject, 20 kg at (0.4, 1.0) m, reach map on.

Serves the app on a free loopback port, loads the page in headless Chromium
(Selenium, Debian's chromium-driver), waits for the answer, the 3D scene and
the whole reach map, and saves the window. Usage: python scripts/screenshot_app.py [PNG]
"""

import os
import shutil
import sys
import time
from pathlib import Path

from fatigue_posture.app import AppServer

ROOT = Path(__file__).resolve().parents[1]


def _wait(d, cond: str, timeout_s: float) -> None:
    t0 = time.perf_counter()
    while not d.execute_script(f"try {{ return {cond}; }} catch (e) {{ return false; }}"):
        if time.perf_counter() - t0 > timeout_s:
            raise SystemExit(f"the page did not reach {cond} within {timeout_s:g} s")
        time.sleep(0.1)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else ROOT / "docs" / "images" / "app.png"
    os.environ.setdefault("SE_OFFLINE", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--hide-scrollbars", "--window-size=1280,900"):
        opts.add_argument(flag)
    with AppServer() as server:
        d = webdriver.Chrome(options=opts, service=Service(executable_path=shutil.which("chromedriver")))
        try:
            d.get(server.url + "/")
            _wait(d, "window.fp.shown >= 1 && window.fp.state === 'idle'", 120)
            d.execute_script("document.getElementById('reach-toggle').click();")
            _wait(d, "window.fp.reach.state === 'done'", 300)
            d.execute_script("window.fpSetWrist(0.4, 1.0);")
            time.sleep(3.0)  # the 3D scene: built by the server, drawn by WebGL
            out.parent.mkdir(parents=True, exist_ok=True)
            d.save_screenshot(str(out))
        finally:
            d.quit()
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
