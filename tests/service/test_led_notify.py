"""Status LED (virtual and sysfs) and systemd notification over a real datagram socket."""

from __future__ import annotations

import os
import socket

import pytest

from appliance.service.led import PATTERNS, VirtualLed, create_led
from appliance.service.notify import Notifier
from appliance.service.settings import SysfsLedSettings


def _fake_led(root, timer: bool = True):
    d = root / "framewright:status"
    d.mkdir(parents=True)
    for name, value in (("brightness", "0"), ("max_brightness", "255"), ("trigger", "none")):
        (d / name).write_text(value)
    if timer:
        (d / "delay_on").write_text("500")
        (d / "delay_off").write_text("500")
    return d


def test_every_documented_pattern_exists_and_virtual_led_records_changes():
    led = VirtualLed()
    for name in ("booting", "running", "attention", "degraded", "fault"):
        led.show(name)
        led.show(name)  # repeating a pattern is no change
    assert led.history == ["booting", "running", "attention", "degraded", "fault"]
    assert set(PATTERNS) >= {"booting", "running", "attention", "degraded", "fault", "off"}


def test_sysfs_led_keeps_the_timer_trigger_and_shows_every_pattern_with_the_delays(tmp_path):
    d = _fake_led(tmp_path)
    led = create_led(SysfsLedSettings(type="sysfs", name="framewright:status", root=tmp_path))
    led.show("fault")
    assert (d / "trigger").read_text().strip() == "timer"
    assert (d / "delay_on").read_text().strip() == "100"
    assert (d / "delay_off").read_text().strip() == "100"
    (d / "trigger").write_text("none [timer] heartbeat")  # as the kernel shows it
    led.show("running")  # steady on: the timer stays (the delay files are not recreated)
    assert (d / "trigger").read_text() == "none [timer] heartbeat"
    assert (d / "delay_off").read_text().strip() == "0"
    assert int((d / "delay_on").read_text()) > 0
    led.close()
    assert (d / "delay_on").read_text().strip() == "0"
    assert int((d / "delay_off").read_text()) > 0
    assert led.problem == ""


def test_sysfs_led_without_timer_trigger_blinks_in_software(tmp_path):
    import time

    d = _fake_led(tmp_path, timer=False)
    led = create_led(SysfsLedSettings(type="sysfs", name="framewright:status", root=tmp_path))
    led.show("fault")  # 100 ms on, 100 ms off
    seen, deadline = set(), time.monotonic() + 5
    while seen != {"0", "255"} and time.monotonic() < deadline:
        seen.add((d / "brightness").read_text().strip() or "0")  # "": read mid-write
        time.sleep(0.01)
    assert seen == {"0", "255"} and "timer trigger" in led.problem
    led.show("running")
    time.sleep(0.25)  # a blink in flight must not overwrite the steady light
    assert (d / "brightness").read_text().strip() == "255"


def test_missing_sysfs_led_is_an_error(tmp_path):
    from drivers.led.sysfs import LedError

    with pytest.raises(LedError):
        create_led(SysfsLedSettings(type="sysfs", name="nope", root=tmp_path))


def _listen(tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2)
    return sock, path


def test_notify_without_notify_socket_is_a_no_op():
    n = Notifier({})
    assert not n.enabled
    assert n.ready() is False and n.watchdog(force=True) is False


def test_ready_status_and_watchdog_reach_a_real_notify_socket(tmp_path):
    sock, path = _listen(tmp_path)
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.watchdog_s == 2.0
    n.ready("running")
    n.status("cycle 3: 5/27 installed")
    n.watchdog()
    n.watchdog()  # within half the interval: not sent again
    n.stopping()
    got = [sock.recv(4096).decode() for _ in range(4)]
    assert got[0] == "READY=1\nSTATUS=running"
    assert got[1] == "STATUS=cycle 3: 5/27 installed"
    assert got[2] == "WATCHDOG=1"
    assert got[3].startswith("STOPPING=1")
    sock.close()


def test_systemd_python_path_sends_to_the_socket_from_the_environment(tmp_path, monkeypatch):
    pytest.importorskip("systemd.daemon")
    sock, path = _listen(tmp_path)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    n = Notifier(dict(os.environ))
    assert n._daemon is not None
    assert n.ready("up")
    assert sock.recv(4096).decode() == "READY=1\nSTATUS=up"
    sock.close()
