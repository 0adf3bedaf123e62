"""The acknowledge button in headless Chromium (Debian's, through selenium and chromedriver):
a stopped robot is shown with its reason; tapping the button without the PIN asks for it;
an emergency stop still pressed is refused with the reason; released at the cell, the crew's
tap clears it and the robot leaves the list."""

from __future__ import annotations

import os

from tests.service.test_browser import PIN, box, browser, page  # noqa: F401 - fixtures


def test_the_crew_acknowledges_a_stopped_robot_on_the_status_page(box, browser) -> None:  # noqa: F811
    url = box.start()
    cobot = box.loop.services.executor.drivers["cobot_2"]
    cobot.inject("emergency_stop")  # before it grasps anything (co-lifts: test_acknowledge.py)
    css, _, until_text, _ = page(browser)

    def click(selector: str) -> None:  # the page re-renders every update: find it afresh
        from selenium.common.exceptions import JavascriptException
        from selenium.webdriver.support.ui import WebDriverWait

        def clicked(d) -> bool:  # type: ignore[no-untyped-def]
            try:
                return bool(d.execute_script(
                    "const b = document.querySelector(arguments[0]);"
                    "if (!b || b.disabled) return false; b.scrollIntoView(); b.click(); return true;",
                    selector))
            except JavascriptException:
                return False
        WebDriverWait(browser, 20, poll_frequency=0.05).until(clicked)

    browser.get(url)
    until_text("#title", "browser site")
    until_text("#stops li[data-robot='cobot_2'] .reason", "emergency stop")
    button = "#stops li[data-robot='cobot_2'] button.ack"
    click(button)  # not logged in: the box asks for the PIN and changes nothing
    until_text("#ack-msg", "Enter the crew PIN")
    assert not cobot.status().available and cobot.acks == []
    css("#pin").send_keys(PIN)
    click("#pin-form button")
    until_text("#who", "logged in")
    click(button)  # the button on the robot is still pressed: refused, with the reason
    until_text("#ack-msg", "refused")
    until_text("#ack-msg", "emergency stop")
    assert not cobot.status().available
    cobot.release_estop()  # pulled up at the cell; the box does not reset it by itself
    until_text("#stops li[data-robot='cobot_2'] .reason", "reset needed")
    click(button)
    until_text("#ack-msg", "Acknowledged by")
    css("#stops-panel[hidden]")  # nobody stopped any more
    assert cobot.status().available
    out = os.environ.get("FRAMEWRIGHT_SCREENSHOT_DIR")
    if out:
        from pathlib import Path

        Path(out, "status-acknowledged.png").write_bytes(browser.get_screenshot_as_png())
