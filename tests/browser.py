"""Headless Chromium (Debian's) through selenium over Debian's chromedriver, for page tests."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
HAVE_BROWSER = Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()
PHONE = (412, 915)


def chrome(profile: Path, size: tuple[int, int] = PHONE, insecure_certs: bool = False,
           home: Path | None = None) -> Any:
    """A started headless Chromium with its own profile folder and window size (`home`: its
    $HOME, whose .pki/nssdb is the trust store Chromium on Linux reads)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--no-first-run", "--disable-background-networking", "--disable-sync",
                "--disable-component-update", f"--user-data-dir={profile}",
                f"--window-size={size[0]},{size[1]}"):
        options.add_argument(arg)
    options.accept_insecure_certs = insecure_certs
    env = None
    if home is not None:
        import os

        env = {**os.environ, "HOME": str(home)}
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER, env=env), options=options)
    driver.set_window_size(*size)
    return driver
