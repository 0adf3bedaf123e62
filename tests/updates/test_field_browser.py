"""(`make test-field`; about 40 s.) The status page in headless Chromium through selenium,
phone sized, over HTTPS to `framewright run` as a real process on a loopback address configured as
the LAN: the page loads, the crew logs in with the PIN, accepts a design from a USB stick and
confirms an install, sees the state change, and the page recovers by itself after a restart."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.browser import CHROMEDRIVER, CHROMIUM, chrome
from tests.conftest import REPO
from tests.fixtures.reference_frame import provisional_design
from tests.updates.conftest import make_office

pytestmark = [
    pytest.mark.skipif(not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()),
                       reason="Debian chromium and chromium-driver are not installed"),
    pytest.mark.skipif(not os.environ.get("FRAMEWRIGHT_FIELD_TESTS"),
                       reason="a real service process: make test-field"),
]
LAN = "127.0.0.2"  # a loopback address standing in for the site network
PIN = "583920"
SITE = "browser site"


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _setup(tmp_path: Path) -> Path:
    """site.yaml, the crew PIN credential, trusted keys, and a stick with a signed design."""
    design = provisional_design().model_dump(mode="json")
    (tmp_path / "components.json").write_text(json.dumps(design))
    office = make_office(tmp_path / "keys")
    new = dict(design, frame_id="W2", wall_name="Wall two")
    stick = tmp_path / "stick"
    stick.mkdir()
    (stick / "wall-two.fwb").write_bytes(office.sign(json.dumps(new).encode(), "2", site=SITE,
                                                     name="wall-two.json"))
    creds = tmp_path / "creds"
    creds.mkdir()
    (creds / "framewright-pin").write_text(PIN)
    cfg = tmp_path / "site.yaml"
    cfg.write_text(f"""
site_name: {SITE}
design: {tmp_path / 'components.json'}
camera: {{type: sim, setting: indoor, clutter: false, people: false, seed: 1}}
service:
  loop_hz: 4
  store: {tmp_path / 'fw.db'}
  http: {{tls: "on", lan_read_only: true}}
  usb: {{enabled: true, mount_dir: {stick}, poll_s: 0.2}}
  updates: {{keys_dir: {office.keys_dir}}}
  sim_crew: {{enabled: false}}
""")
    return cfg


class Box:
    """`framewright run` as a process, restartable on the same port."""

    def __init__(self, tmp_path: Path, cfg: Path) -> None:
        self.tmp, self.cfg, self.port = tmp_path, cfg, _free_port(LAN)
        self.proc: subprocess.Popen[str] | None = None
        self.starts = 0

    def start(self) -> str:
        env = {**os.environ, "CREDENTIALS_DIRECTORY": str(self.tmp / "creds")}
        env.pop("NOTIFY_SOCKET", None)
        self.starts += 1
        log = (self.tmp / f"service-{self.starts}.log").open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "appliance.cli", "run", "--config", str(self.cfg), "--host",
             LAN, "--port", str(self.port), "--quiet"], cwd=REPO, env=env,
            stdout=subprocess.PIPE, stderr=log, text=True)
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("status page: "):
                return line.split(": ", 1)[1].split()[0]
        raise AssertionError((self.tmp / f"service-{self.starts}.log").read_text()[-2000:])

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)


@pytest.fixture
def box(tmp_path):
    b = Box(tmp_path, _setup(tmp_path))
    yield b
    b.stop()


@pytest.fixture
def browser(tmp_path):
    # a phone, which trusts the box's certificate once
    driver = chrome(tmp_path / "profile", insecure_certs=True)
    yield driver
    driver.quit()


def test_phone_logs_in_accepts_a_design_confirms_an_install_and_survives_a_restart(box, browser):
    from selenium.common.exceptions import NoSuchElementException, StaleElementReferenceException
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    url = box.start()
    assert url.startswith(f"https://{LAN}:")
    health = httpx.get(url + "v1/health", verify=False, trust_env=False).json()
    assert len(health["tls_fingerprint"].split(":")) == 32
    wait = WebDriverWait(browser, 20)

    def css(selector: str):
        return wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, selector)))

    def click(selector: str) -> None:
        def clicked(d) -> bool:  # the page re-renders lists on every update
            try:
                d.find_element(By.CSS_SELECTOR, selector).click()
                return True
            except (StaleElementReferenceException, NoSuchElementException):
                return False
        wait.until(clicked)

    def until_text(selector: str, fragment: str):
        wait.until(ec.text_to_be_present_in_element((By.CSS_SELECTOR, selector), fragment))

    browser.get(url)
    until_text("#title", SITE)  # the read-only view loads for a LAN client without a login
    pending = css("#update-list li.pending")  # the stick's bundle waits for the crew
    assert "design 2 W2" in pending.text and "usb:wall-two.fwb" in pending.text
    css("#pin").send_keys(PIN)
    click("#pin-form button")
    until_text("#who", "logged in")
    click("#update-list li.pending button.accept")
    until_text("#title", "Wall two")  # switched in at the next safe point
    until_text("#update-list li.active", "accepted by pin session 1")
    click("li[data-component='bottom_plate'] button.install")
    until_text("#confirm-msg", "Stored: bottom_plate installed")
    css("li.installed[data-component='bottom_plate']")  # the next cycle's state, over SSE

    box.stop()
    until_text("#health", "reconnecting")
    box.start()
    wait.until(lambda d: d.find_element(By.ID, "health").text not in ("reconnecting", "offline"))
    until_text("#title", "Wall two")  # the accepted design is still the one in force
    css("li.installed[data-component='bottom_plate']")
    entries = httpx.get(url + "v1/updates", verify=False, trust_env=False).json()["entries"]
    active = [e for e in entries if e["status"] == "active"]
    assert [(e["version"], e["frame_id"]) for e in active] == [("2", "W2")]  # kept on restart
    shot = browser.get_screenshot_as_png()
    assert shot[:4] == b"\x89PNG"
    out = os.environ.get("FRAMEWRIGHT_SCREENSHOT_DIR")
    if out:
        Path(out, "status-phone.png").write_bytes(shot)
