"""Screenshot of the app for the docs (docs/images/app.png): the paper's subject, 20 kg at (0.4, 1.0) m, reach map on.

Serves the app on a free loopback port, loads the page in headless Chromium
(Selenium, Debian's chromium-driver), waits for the answer, the 3D scene and
the whole reach map, and saves the window. Usage: python scripts/screenshot_app.py [PNG]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import chromium_driver, wait_page  # noqa: E402

from fatigue_posture.app import AppServer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else ROOT / "docs" / "images" / "app.png"
    with AppServer() as server:
        d = chromium_driver(1280, 900)
        try:
            d.get(server.url + "/")
            wait_page(d, "window.fp.shown >= 1 && window.fp.state === 'idle'", 120)
            d.execute_script("document.getElementById('reach-toggle').click();")
            wait_page(d, "window.fp.reach.state === 'done'", 300)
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
