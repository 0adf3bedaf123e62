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
