"""Shared timing helper for the scripts/bench_*.py benchmarks."""

import os
import platform
import statistics
import time


def median_time(fun, repeats: int = 2000, warmup: int = 20) -> float:
    """Median wall time of one call of ``fun()`` over ``repeats`` calls, s."""
    for _ in range(warmup):
        fun()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def median_with_result(fun, repeats: int):
    """``(median wall time s, last result)`` of ``repeats`` calls of ``fun()`` (no warm-up: for slow calls)."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def machine() -> str:
    """One line describing the machine the figures come from."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


#: headless Chromium for the page benchmarks and screenshots (software WebGL, no network services)
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                  "--hide-scrollbars")


def chromium_driver(width: int = 1280, height: int = 900):
    """A Selenium driver of Debian's chromium through its chromium-driver (nothing downloaded: ``SE_OFFLINE``)."""
    import shutil

    os.environ.setdefault("SE_OFFLINE", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for flag in CHROMIUM_FLAGS + (f"--window-size={width},{height}",):
        opts.add_argument(flag)
    return webdriver.Chrome(options=opts, service=Service(executable_path=shutil.which("chromedriver")))


def wait_page(d, cond: str, timeout_s: float = 120.0, poll_s: float = 0.05) -> None:
    """Wait until the JavaScript expression ``cond`` is true in the page (SystemExit after ``timeout_s``)."""
    t0 = time.perf_counter()
    while not d.execute_script(f"try {{ return {cond}; }} catch (e) {{ return false; }}"):
        if time.perf_counter() - t0 > timeout_s:
            raise SystemExit(f"the page did not reach {cond} within {timeout_s:g} s")
        time.sleep(poll_s)
