"""Headless Chromium for the viewer's tests and frame-rate measurement (Debian's chromium + chromium-driver).

Selenium is given both binaries explicitly, so it never runs selenium-manager (which would try to
download a browser); the flags keep Chromium off the network entirely (a closed network refuses
its background connections, which otherwise stall start-up). Selenium is a test extra: imported
only when a driver is made.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--allow-file-access-from-files")


def find_browser() -> tuple[str, str] | None:
    """``(chromium, chromedriver)`` paths (``$CHROMIUM``/``$CHROMEDRIVER`` or on PATH), or None."""
    chromium = shutil.which(os.environ.get("CHROMIUM", "")) or shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which(os.environ.get("CHROMEDRIVER", "")) or shutil.which("chromedriver")
    if not chromium or not driver:
        return None
    return chromium, driver


def make_driver(profile_dir: str | Path, width: int = 1100, height: int = 1000):
    """A selenium Chrome driver on headless Chromium with a fresh profile in ``profile_dir``.

    Raises:
        RuntimeError: chromium or chromedriver is not installed (``make browser``).
    """
    found = find_browser()
    if found is None:
        raise RuntimeError("chromium/chromedriver not found: apt-get install chromium chromium-driver (make browser)")
    # selenium comes with the test extra only: the viewer itself never needs it
    from selenium import webdriver  # noqa: PLC0415 - see above
    from selenium.webdriver.chrome.service import Service  # noqa: PLC0415 - see above

    chromium, driver = found
    Path(profile_dir).mkdir(parents=True, exist_ok=True)
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile_dir}")
    opts.add_argument(f"--window-size={width},{height}")
    return webdriver.Chrome(service=Service(executable_path=driver), options=opts)
