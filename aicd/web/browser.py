"""A headless Chromium on the web view, for the browser tests and ``aicbench loop --load web``.

Debian's ``chromium`` and ``chromium-driver`` (``scripts/setup.sh`` installs them as root),
driven by selenium with the system chromedriver given explicitly, so that selenium never
runs Selenium Manager and never downloads a browser or a driver.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

CHROMIUM_PATHS = ("/usr/bin/chromium", "/usr/bin/chromium-browser")
CHROMEDRIVER_PATHS = ("/usr/bin/chromedriver",)


def missing() -> str | None:
    """Why a headless browser cannot start here (None: it can)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[dev]', or ./scripts/setup.sh)"
    if _first(CHROMIUM_PATHS) is None:
        return "no chromium (as root: apt-get install chromium chromium-driver; scripts/setup.sh)"
    if _first(CHROMEDRIVER_PATHS) is None:
        return "no chromedriver (as root: apt-get install chromium-driver; scripts/setup.sh)"
    return None


def _first(paths: tuple[str, ...]) -> str | None:
    for p in paths:
        if Path(p).is_file():
            return p
    return None


def headless_chromium(width: int = 1400, height: int = 1300) -> Any:
    """A selenium WebDriver (browser console logs kept: ``driver.get_log("browser")``)."""
    reason = missing()
    if reason is not None:
        raise RuntimeError(reason)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = _first(CHROMIUM_PATHS) or ""
    for arg in (
        "--headless=new",
        "--no-sandbox",  # as root (CI) chromium refuses to start with its sandbox
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-extensions",
        "--no-first-run",
        f"--window-size={width},{height}",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver_path = _first(CHROMEDRIVER_PATHS) or shutil.which("chromedriver") or ""
    return webdriver.Chrome(service=Service(executable_path=driver_path), options=options)


def console_errors(driver: Any) -> list[dict[str, Any]]:
    """SEVERE entries of the browser console since the last call."""
    return [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def stats(driver: Any) -> dict[str, Any]:
    """The page's own counters (``window.aicdWeb.stats`` in static/app.js)."""
    result: dict[str, Any] = driver.execute_script("return window.aicdWeb.stats")
    return result
