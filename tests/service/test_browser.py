"""The status page in headless Chromium (Debian's) through selenium and chromedriver, phone
sized, over HTTPS on a loopback address configured as the LAN: the page loads, the crew logs
in with the PIN, accepts a signed design from a USB stick, confirms an install, sees the state
change, and after the service restarts the page recovers by itself.

The service here is the real loop, store, update staging and uvicorn in this process (the
truth camera keeps it fast); tests/updates/test_field_browser.py runs the same story against
`framewright run` as a separate process (`make test-field`)."""

from __future__ import annotations

import json
import os
import socket
import threading
from pathlib import Path

import pytest

from appliance.service.app import AppServices, create_app
from appliance.service.auth import Authenticator
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.runner import start_http
from appliance.service.sessions import SessionKeeper
from appliance.service.tls import tls_for
from appliance.state.store import Store
from appliance.updates.service import attach
from tests.browser import CHROMEDRIVER, CHROMIUM, chrome
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import build_test_services
from tests.updates.conftest import make_office

pytestmark = pytest.mark.skipif(not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()),
                                reason="Debian chromium and chromium-driver are not installed")
LAN = "127.0.0.2"  # a loopback address standing in for the site network
PIN = "583920"
SITE = "browser site"


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class Box:
    """The service (loop thread, staging, HTTPS) started and restarted on one store and port."""

    def __init__(self, tmp_path: Path) -> None:
        office = make_office(tmp_path / "keys")
        stick = tmp_path / "stick"
        stick.mkdir()
        new = dict(provisional_design().model_dump(mode="json"), frame_id="W2",
                   wall_name="Wall two")
        (stick / "wall-two.fwb").write_bytes(office.sign(json.dumps(new).encode(), "2",
                                                         site=SITE, name="wall-two.json"))
        self.config = make_config(tmp_path, loop_hz=5, http={"tls": "on"},
                                  usb={"enabled": True, "mount_dir": str(stick), "poll_s": 0.05},
                                  updates={"keys_dir": str(office.keys_dir)})
        self.config.site_name = SITE
        self.tmp, self.port = tmp_path, _free_port(LAN)

    def start(self) -> str:
        from appliance.design.model import parse_design

        store = Store(self.config.service.store)
        found = store.design()
        if found is None:
            design = provisional_design()
            version = store.add_design(design.model_dump(mode="json"), "config")
        else:
            version, design = found[0], parse_design(found[1], "store")
        self.loop = ServiceLoop(self.config.service, store,
                                build_test_services(self.config, design), version, VirtualLed())
        self.loop.settings_site = SITE
        self.loop.resume()
        self.hooks = attach(self.config, self.tmp,
                            lambda c, d, b: build_test_services(c, d), self.loop)
        tls = tls_for(self.config.service.http, LAN, self.tmp)
        auth = Authenticator(None, PIN)
        auth.keeper = self.keeper = SessionKeeper(self.config.service.store)
        app = create_app(self.config, AppServices(self.loop, auth,
                                                  updates=self.hooks.updates,
                                                  tls_fingerprint=tls.fingerprint))
        self.http = start_http(app, LAN, self.port, tls)
        self.stop_flag = threading.Event()
        self.thread = threading.Thread(target=self.loop.run, args=(self.stop_flag,), kwargs={
            "after_cycle": self.hooks.after_cycle, "between": self.hooks.between}, daemon=True)
        self.thread.start()
        return self.http.url

    def stop(self) -> None:
        self.stop_flag.set()
        self.thread.join(timeout=10)
        self.loop.stopping.set()
        self.http.stop()
        self.loop.shutdown()
        self.hooks.updates.ledger.close()
        self.keeper.close()


@pytest.fixture
def box(tmp_path):
    b = Box(tmp_path)
    os.environ.pop("NOTIFY_SOCKET", None)
    yield b
    if not b.stop_flag.is_set():
        b.stop()


@pytest.fixture
def browser(tmp_path):
    # a phone, which trusts the box's certificate once
    driver = chrome(tmp_path / "profile", insecure_certs=True)
    yield driver
    driver.quit()


def page(browser):
    """Waiting helpers: the page re-renders its lists on every update."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    wait = WebDriverWait(browser, 20, poll_frequency=0.05)

    def css(selector: str):
        return wait.until(ec.presence_of_element_located((By.CSS_SELECTOR, selector)))

    def click(selector: str) -> None:
        # found and pressed in one script: a list redrawn between a lookup and a click would
        # leave selenium a stale element; only a button a person can see is pressed
        wait.until(lambda d: d.execute_script(
            "const b = document.querySelector(arguments[0]);"
            "if (!b || !b.checkVisibility()) return false; b.click(); return true;", selector))

    def until_text(selector: str, fragment: str) -> None:
        wait.until(ec.text_to_be_present_in_element((By.CSS_SELECTOR, selector), fragment))

    def until_not_text(selector: str, fragments: tuple[str, ...]) -> None:
        wait.until(lambda d: d.find_element(By.CSS_SELECTOR, selector).text not in fragments)

    return css, click, until_text, until_not_text


def visible_actions(browser) -> list[str]:
    """The labels of the buttons a person can see and press, the login's own aside (read in
    one script: the page redraws its lists on every update)."""
    return browser.execute_script(
        "return Array.from(document.querySelectorAll('main button'))"
        ".filter((b) => b.checkVisibility() && b.textContent !== 'Log in')"
        ".map((b) => b.textContent);")


def test_phone_logs_in_accepts_a_design_confirms_an_install_and_recovers_after_restart(
        box, browser):
    url = box.start()
    assert url == f"https://{LAN}:{box.port}/"
    css, click, until_text, until_not_text = page(browser)
    browser.get(url)
    until_text("#title", SITE)  # the read-only view loads for a LAN client without a login
    until_text("#update-list li.pending", "design 2 W2 from usb:wall-two.fwb: pending")
    css("li[data-component] button")  # the components' list is drawn ...
    assert visible_actions(browser) == []  # ... and shows state, not actions, before a login
    css("#pin").send_keys(PIN)
    click("#pin-form button")
    until_text("#who", "logged in")
    shown = visible_actions(browser)
    assert "Roll back to the previous design" in shown and "Accept" in shown
    assert "I installed it" in shown
    click("#update-list li.pending button.accept")
    until_text("#title", "Wall two")  # switched in at the loop's next safe point
    until_text("#update-list li.active", "accepted by pin session 1")
    assert box.loop.services.design.frame_id == "W2"
    click("li[data-component='top_plate_layer_2'] button.install")  # built last by robots
    until_text("#confirm-msg", "Stored: top_plate_layer_2 installed")
    css("li.installed[data-component='top_plate_layer_2']")  # the next cycle's state, over SSE
    assert ("top_plate_layer_2", "installed") in [  # stored (the loop's set moves on by itself)
        (c.component_id, c.action) for c in box.loop.store.confirmations()]

    box.stop()
    until_text("#health", "reconnecting")
    box.start()
    until_not_text("#health", ("reconnecting", "offline", "connecting"))
    until_text("#title", "Wall two")  # the accepted design is still the one in force
    css("li.installed[data-component='top_plate_layer_2']")
    until_text("#events", "resumed at cycle")  # what happened while away, from the store
    until_text("#who", "logged in")  # the phone's session survived the restart
    # no new login needed (the robots may have set this one meanwhile: either tap is a write)
    click("li[data-component='top_plate_layer_1'] button")
    until_text("#confirm-msg", "Stored: top_plate_layer_1 ")
    shot = browser.get_screenshot_as_png()
    assert shot[:4] == b"\x89PNG"
    out = os.environ.get("FRAMEWRIGHT_SCREENSHOT_DIR")
    if out:
        Path(out, "status-phone.png").write_bytes(shot)
