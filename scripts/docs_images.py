"""Regenerate the figures of the documentation (docs/images/) from the commands the docs show.

Each image is written by the command named beside it, run on this checkout into a scratch folder, then copied; the 3D viewer's page
is screenshotted by headless Chromium (Debian's chromium: scripts/install_browser.sh) and the app by scripts/screenshot_app.py.
Usage: python scripts/docs_images.py [--only NAME ...]   (about 2 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
CLI = [sys.executable, "-m", "fatigue_posture.cli"]

#: image → (the command's arguments, output folder name, the file it writes there)
FIGURES = {
    "posture.png": (["solve", "--out", "{out}"], "solve", "posture.png"),
    "fatigue.png": (["solve", "--out", "{out}"], "solve", "fatigue.png"),
    "reach_map.png": (["run", str(ROOT / "examples" / "reach_map.toml"), "--out", "{out}"], "reach", "sweep_map.png"),
    "switching_strategy.png": (["solve", "--strategy", "switching", "--phases", "4", "--out", "{out}"], "switching", "strategy.png"),
    "switching_postures.png": (["solve", "--strategy", "switching", "--phases", "4", "--out", "{out}"], "switching",
                               "strategy_postures.png"),
    "work_rest_timeline.png": (["schedule", str(ROOT / "examples" / "work_rest.toml"), "--out", "{out}"], "work_rest", "timeline.png"),
    "work_rest_duty_cycle.png": (["schedule", str(ROOT / "examples" / "work_rest.toml"), "--out", "{out}"], "work_rest",
                                 "cycles_vs_duty_cycle.png"),
}
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--hide-scrollbars", "--virtual-time-budget=8000"]


def _figures(scratch: Path, only: set[str]) -> None:
    done: set[str] = set()
    for image, (args, folder, written) in FIGURES.items():
        if only and image not in only:
            continue
        out = scratch / folder
        if folder not in done:
            subprocess.run([*CLI, *[a.format(out=out) for a in args], "--quiet"], check=True)
            done.add(folder)
        shutil.copyfile(out / written, IMAGES / image)
        print(f"wrote docs/images/{image}")


def _viewer(scratch: Path) -> None:
    out = scratch / "solve"
    if not (out / "viewer.html").exists():
        subprocess.run([*CLI, "solve", "--out", str(out), "--quiet"], check=True)
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    subprocess.run([chromium, *CHROMIUM_FLAGS, "--window-size=720,810", f"--screenshot={IMAGES / 'viewer.png'}",
                    (out / "viewer.html").as_uri()], check=True, capture_output=True, timeout=300)
    print("wrote docs/images/viewer.png")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", default=[], metavar="NAME", help="only these images (e.g. posture.png viewer.png app.png)")
    only = set(parser.parse_args(argv).only)
    with tempfile.TemporaryDirectory(prefix="fp-docs-images-") as tmp:
        _figures(Path(tmp), only)
        if not only or "viewer.png" in only:
            _viewer(Path(tmp))
    if not only or "app.png" in only:
        subprocess.run([sys.executable, str(ROOT / "scripts" / "screenshot_app.py"), str(IMAGES / "app.png")], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
