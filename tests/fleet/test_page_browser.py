"""The fleet page in headless Chromium (Debian's, through selenium and chromedriver) over a real
HTTP server on loopback: 120 cells arrive a page of 50 at a time, the crew pages through them,
a cell that goes offline shows so, and a malformed message changes nothing on the page."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from appliance.fleet.board import Board, MalformedError
from appliance.fleet.topics import envelope
from appliance.fleet.view import create_fleet_app
from appliance.service.runner import start_http
from tests.browser import HAVE_BROWSER, chrome

pytestmark = pytest.mark.skipif(not HAVE_BROWSER,
                                reason="Debian chromium and chromium-driver are not installed")


def _send(board: Board, site: str, cell: str, name: str, data: dict[str, object],
          n: int = 0) -> None:
    doc = envelope(name if name != "events" else "event", site, cell, data,
                   f"q{site}{cell}-{n}" if n else None, n or None)
    board.on_message(f"framewright/{site}/{cell}/{name}", json.dumps(doc).encode(), False)


def test_the_page_pages_through_a_hundred_and_twenty_cells(tmp_path: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    board = Board()
    for i in range(120):
        site, cell = f"site{i // 60}", f"cell{i % 60:03d}"
        _send(board, site, cell, "link", {"online": True, "link_seq": 1, "epoch": "e"})
        _send(board, site, cell, "status", {"design": f"wall {i}", "health": "ok",
                                            "installed": ["a"], "components": ["a", "b"]}, 1)
    http = start_http(create_fleet_app(board, None), "127.0.0.1", 0)
    browser = chrome(tmp_path / "profile", (1280, 900))
    wait = WebDriverWait(browser, 20, poll_frequency=0.05)

    def shows(text: str) -> None:
        wait.until(ec.text_to_be_present_in_element((By.ID, "range"), text))
    try:
        browser.get(http.url)
        shows("1-50 of 120")
        assert len(browser.find_elements(By.CSS_SELECTOR, "section.cell")) == 50
        assert browser.execute_script(
            "return document.getElementById('cell-site0-cell000').dataset.online") == "true"
        browser.find_element(By.ID, "next").click()
        shows("51-100 of 120")
        browser.find_element(By.ID, "next").click()
        shows("101-120 of 120")
        assert len(browser.find_elements(By.CSS_SELECTOR, "section.cell")) == 20
        _send(board, "site1", "cell059", "link", {"online": False, "link_seq": 1, "epoch": "e"})
        with pytest.raises(MalformedError):
            _send(board, "site1", "cell058", "state", {"installed": 5}, 2)
        def attr(selector: str, key: str) -> str:  # read in the page: cards redrawn every 2 s
            return str(browser.execute_script(
                f"return document.querySelector('{selector}').dataset.{key}"))
        wait.until(lambda _b: attr("#cell-site1-cell059", "online") == "false")
        assert attr("#cell-site1-cell058 .progress", "installed") == "1"
        browser.find_element(By.ID, "prev").click()
        shows("51-100 of 120")
    finally:
        browser.quit()
        http.stop()
