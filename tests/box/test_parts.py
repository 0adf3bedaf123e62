"""A part missing at boot is retried in the background with doubling waits, then used."""

from __future__ import annotations

import time

import pytest

from appliance.service.health import Health
from appliance.service.parts import PartMissingError, Retrying, sync_health


def test_a_part_is_retried_with_doubling_waits_until_it_opens_and_health_follows():
    calls: list[float] = []

    def attempt() -> str:
        calls.append(time.monotonic())
        if len(calls) < 4:
            raise OSError("no such device")
        return "camera"

    part = Retrying("camera", attempt, first_wait_s=0.0, initial_s=0.05, max_s=1.0)
    health = Health(fault_after=3)
    with pytest.raises(PartMissingError, match="camera"):
        part.get()
    deadline = time.monotonic() + 10
    while not part.ready:
        sync_health(health, {"camera": part})
        assert time.monotonic() < deadline
        time.sleep(0.01)
    gaps = [b - a for a, b in zip(calls, calls[1:], strict=False)]
    assert gaps[1] > 1.5 * gaps[0] and gaps[2] > 1.5 * gaps[1]  # 0.05, 0.1, 0.2 s
    assert health.parts["camera"].status == "down" and "no such device" in health.parts[
        "camera"].detail
    sync_health(health, {"camera": part})
    assert part.get() == "camera" and health.parts["camera"].status == "ok"


def test_an_led_missing_at_start_is_opened_later_and_shows_the_current_pattern(tmp_path):
    from appliance.service.led import create_led
    from appliance.service.parts import LaterLed
    from appliance.service.settings import SysfsLedSettings

    settings = SysfsLedSettings(type="sysfs", name="framewright:status", root=tmp_path)
    led = LaterLed(lambda: create_led(settings), "no such LED", initial_s=0.05)
    led.show("fault")
    assert led.pattern == "fault" and "retrying" in led.problem
    d = tmp_path / "framewright:status"  # the overlay is loaded late
    d.mkdir()
    for name, value in (("brightness", "0"), ("max_brightness", "1"), ("trigger", "none"),
                        ("delay_on", "500"), ("delay_off", "500")):
        (d / name).write_text(value)
    deadline = time.monotonic() + 10
    while not led.part.ready:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    led.refresh()
    assert (d / "delay_on").read_text().strip() == "100" and led.problem == ""
    led.close()
    assert (d / "delay_on").read_text().strip() == "0"


def test_a_robot_whose_driver_cannot_be_created_is_reported_not_fatal(monkeypatch):
    from appliance.execution import driver as drivers
    from appliance.execution.settings import ExecutionSettings
    from appliance.planning.settings import TeamSettings
    from appliance.service.parts import MissingCobot, connect_later, open_cobot

    monkeypatch.setitem(drivers.DRIVERS, "ur", ("drivers.cobots.not_installed", "URCobot"))
    robot = TeamSettings().robots[0]
    cobot = open_cobot(robot, ExecutionSettings(driver="ur"))
    assert isinstance(cobot, MissingCobot) and not cobot.status().available
    part = connect_later(robot.name, cobot)
    deadline = time.monotonic() + 5
    while part.attempts < 1 or not part.error:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert not part.ready and "not_installed" in part.detail()
    part.stop()
