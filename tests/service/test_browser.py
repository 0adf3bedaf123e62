"""The status page in headless Chromium (Debian's), driven over chromedriver's WebDriver API:
it renders offline from the box alone, and a confirm tap (with the crew PIN) reaches the state."""

from __future__ import annotations

import base64
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import PIN

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = pytest.mark.skipif(not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()),
                                reason="Debian chromium and chromium-driver are not installed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class WebDriver:
    """The few WebDriver commands the test needs, over plain HTTP."""

    def __init__(self, url: str, profile: Path) -> None:
        self.http = httpx.Client(base_url=url, timeout=60, trust_env=False)
        args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--disable-dev-shm-usage", f"--user-data-dir={profile}"]
        caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
            "binary": CHROMIUM, "args": args}}}}
        reply = self.http.post("/session", json=caps).json()["value"]
        self.sid = reply["sessionId"]
        self.cmd("POST", "timeouts", {"implicit": 15000, "script": 15000})

    def cmd(self, method: str, path: str, body: dict | None = None):
        r = self.http.request(method, f"/session/{self.sid}/{path}", json=body)
        value = r.json()["value"]
        if r.status_code != 200:
            raise AssertionError(f"WebDriver {path}: {value}")
        return value

    def find(self, css: str) -> str:
        found = self.cmd("POST", "element", {"using": "css selector", "value": css})
        return next(iter(found.values()))

    def click(self, css: str) -> None:
        self.cmd("POST", f"element/{self.find(css)}/click", {})

    def type(self, css: str, text: str) -> None:
        self.cmd("POST", f"element/{self.find(css)}/value", {"text": text})

    def text(self, css: str) -> str:
        return str(self.cmd("GET", f"element/{self.find(css)}/text"))

    def wait_for(self, script: str) -> object:
        """Run an async script that resolves when the page reaches the wanted state."""
        return self.cmd("POST", "execute/async", {"script": script, "args": []})

    def close(self) -> None:
        self.http.delete(f"/session/{self.sid}")
        self.http.close()


@pytest.fixture
def browser(tmp_path):
    port = _free_port()
    proc = subprocess.Popen([CHROMEDRIVER, f"--port={port}"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        with httpx.Client(trust_env=False) as c:
            while True:
                try:
                    if c.get(f"{url}/status", timeout=1).status_code == 200:
                        break
                except httpx.TransportError:
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise AssertionError("chromedriver did not start") from None
                    try:
                        proc.wait(timeout=0.05)  # wait for it to listen (or to exit)
                    except subprocess.TimeoutExpired:
                        pass
        driver = WebDriver(url, tmp_path / "profile")
        yield driver
        driver.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)


WAIT_INSTALLED = """
const done = arguments[arguments.length - 1];
const check = () => {
  const li = document.querySelector("li[data-component='bottom_plate']");
  if (li && li.classList.contains("installed")) done(li.className); else setTimeout(check, 50);
};
check();"""


def test_confirm_tap_on_the_status_page_reaches_the_state(svc, browser, tmp_path):
    svc.cycle()
    browser.cmd("POST", "window/rect", {"width": 412, "height": 1400})
    browser.cmd("POST", "url", {"url": svc.http.url})
    assert "0 of 27 installed" in browser.text("#progress-text")
    browser.click("li[data-component='bottom_plate'] button")
    browser.find("#pin-form:not([hidden])")  # the phone is asked for the crew PIN once
    browser.type("#pin", PIN)
    browser.click("#pin-form button")
    browser.wait_for("""const done = arguments[arguments.length - 1];
      const check = () => document.getElementById('confirm-msg').textContent.startsWith('Stored')
        ? done(true) : setTimeout(check, 50);
      check();""")
    assert [(c.component_id, c.action, c.who) for c in svc.store.confirmations()] == [
        ("bottom_plate", "installed", "pin session 1 (127.0.0.1)")]
    svc.cycle()  # the next state update uses the confirmation; the page follows over SSE
    assert "installed" in browser.wait_for(WAIT_INSTALLED)
    assert "bottom_plate" in svc.client.get("/state").json()["installed"]
    shot = base64.b64decode(browser.cmd("GET", "screenshot"))
    assert shot[:4] == b"\x89PNG"
    out = os.environ.get("FRAMEWRIGHT_SCREENSHOT_DIR")
    if out:
        Path(out, "status-phone.png").write_bytes(shot)
