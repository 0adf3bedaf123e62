"""The unit file keeps what the appliance relies on (notify, watchdog, credentials, state)."""

from __future__ import annotations

import configparser

from tests.conftest import REPO


def _unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string((REPO / "image-build/systemd/framewright.service").read_text()
                       .replace("LoadCredential=framewright-pin", "LoadCredential2=framewright-pin"))
    return parser


def test_unit_is_type_notify_with_watchdog_credentials_and_state_directory():
    service = _unit()["Service"]
    assert service["Type"] == "notify"
    assert int(service["WatchdogSec"]) > 0
    assert service["LoadCredential"].startswith("framewright-token:")
    assert service["StateDirectory"] == "framewright"
    assert service["ExecStart"].split()[1:3] == ["run", "--config"]


def test_watchdog_matches_the_default_setting():
    from appliance.service.settings import ServiceSettings

    assert float(_unit()["Service"]["WatchdogSec"]) == ServiceSettings().watchdog_s


def test_the_unit_starts_without_a_stick_logs_as_framewright_and_sets_the_led_when_gone():
    service = _unit()["Service"]
    assert service["ReadOnlyPaths"] == "-/media/framewright"
    assert service["SyslogIdentifier"] == "framewright"
    assert service["ExecStopPost"].startswith("+") and "appliance.service.stophook" in service[
        "ExecStopPost"]
    rules = (REPO / "image-build/udev/99-framewright.rules").read_text()
    assert "delay_on delay_off" in rules and "echo timer >" in rules


def test_security_exposure_of_every_shipped_unit_is_at_most_2_5():
    import re
    import shutil
    import subprocess

    import pytest

    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze is not installed")
    units = sorted((REPO / "image-build/systemd").glob("*.service"))
    assert [u.name for u in units] == ["framewright-rollback.service",
                                       "framewright-updater.service", "framewright.service"]
    for unit in units:
        out = subprocess.run(["systemd-analyze", "security", "--offline=true", str(unit)],
                             capture_output=True, text=True, timeout=60, cwd="/").stdout
        found = re.search(rf"Overall exposure level for {unit.name}: ([0-9.]+)", out)
        assert found and float(found.group(1)) <= 2.5, out[-500:]


def test_nothing_root_runs_is_left_writable_by_the_service():
    unit = _unit()["Service"]
    assert "/opt/framewright" not in unit.get("ReadWritePaths", "")
    assert unit["ExecStartPre"].startswith("+/")  # no "-": a failing boot counter fails the start
    postinst = (REPO / "image-build/debian/postinst").read_text()
    assert "chown framewright" not in postinst and 'chown -R -h root:root "$APP"' in postinst


def test_the_stop_hook_shows_fault_unless_the_service_stopped_cleanly(tmp_path):
    import os
    import subprocess
    import sys

    led = tmp_path / "leds" / "framewright:status"
    led.mkdir(parents=True)
    for name, value in (("brightness", "1"), ("max_brightness", "1"), ("trigger", "[timer]"),
                        ("delay_on", "1"), ("delay_off", "0")):
        (led / name).write_text(value)
    config = tmp_path / "site.yaml"
    config.write_text(f"service: {{led: {{type: sysfs, name: 'framewright:status', "
                      f"root: {tmp_path / 'leds'}}}}}\n")

    def hook(result: str) -> None:
        env = {**os.environ, "SERVICE_RESULT": result, "EXIT_STATUS": "9"}
        done = subprocess.run([sys.executable, "-m", "appliance.service.stophook", "--config",
                               str(config)], cwd=REPO, env=env, capture_output=True, timeout=60)
        assert done.returncode == 0

    hook("success")
    assert (led / "delay_off").read_text().strip() == "0"  # a clean stop: left as it was
    hook("watchdog")
    assert (led / "delay_on").read_text().strip() == "100"
    assert (led / "delay_off").read_text().strip() == "100"
