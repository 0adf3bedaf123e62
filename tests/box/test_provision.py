"""`framewright provision` into a temporary root: site files, root-only secrets, idempotence."""

from __future__ import annotations

import stat

import pytest

from appliance.cli import main
from appliance.config import load_config


def _provision(root, *flags: str) -> int:
    return main(["provision", "--root", str(root), "--hostname", "box-7", *flags])


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_first_boot_writes_site_files_and_root_only_secrets(tmp_path, capsys):
    assert _provision(tmp_path, "--site-name", "Hall 3", "--camera", "sim") == 0
    out = capsys.readouterr().out
    etc = tmp_path / "etc/framewright"
    config, _ = load_config(etc / "site.yaml")
    assert config.site_name == "Hall 3"
    assert config.workcell == (etc / "workcell.yaml").resolve()  # the site file names it
    assert config.design.is_file() and config.service.http.host == "0.0.0.0"
    pin = (etc / "credentials/crew-pin").read_text().strip()
    token = (etc / "credentials/site-token").read_text().strip()
    assert pin.isdigit() and len(pin) >= 6 and len(token) >= 32
    assert _mode(etc / "credentials") == 0o700
    assert _mode(etc / "credentials/crew-pin") == _mode(etc / "credentials/site-token") == 0o600
    assert f"crew PIN: {pin}" in out and "https://box-7:8080/" in out
    assert token not in out  # the token stays in its file


def test_running_again_changes_nothing_and_a_flag_changes_only_its_key(tmp_path, capsys):
    _provision(tmp_path, "--camera", "sim")
    etc = tmp_path / "etc/framewright"
    before = {p.name: p.read_bytes() for p in etc.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert _provision(tmp_path) == 0
    assert "0 files written" in capsys.readouterr().out
    assert {p.name: p.read_bytes() for p in etc.rglob("*") if p.is_file()} == before
    _provision(tmp_path, "--http-port", "8443")
    config, _ = load_config(etc / "site.yaml")
    assert config.service.http.port == 8443 and config.camera.type == "sim"
    assert (etc / "credentials/crew-pin").read_bytes() == before["crew-pin"]
    _provision(tmp_path, "--rotate-pin", "--pin-digits", "8")
    assert len((etc / "credentials/crew-pin").read_text().strip()) == 8


def test_cobots_on_can_get_a_networkd_file_at_the_site_bitrate(tmp_path):
    _provision(tmp_path, "--cobot-driver", "canopen", "--can-channel", "can1",
               "--can-bitrate", "250000")
    network = (tmp_path / "etc/systemd/network/80-framewright-can1.network").read_text()
    assert "Name=can1" in network and "BitRate=250000" in network
    config, _ = load_config(tmp_path / "etc/framewright/site.yaml")
    assert config.execution.canopen.bitrate == 250000 and config.execution.driver == "canopen"


@pytest.mark.parametrize("flags", [("--pin-digits", "4"), ("--http-port", "70000")])
def test_bad_answers_exit_2_and_keep_what_is_there(tmp_path, capsys, flags):
    _provision(tmp_path, "--camera", "sim")
    site = (tmp_path / "etc/framewright/site.yaml").read_bytes()
    assert _provision(tmp_path, *flags) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert (tmp_path / "etc/framewright/site.yaml").read_bytes() == site


def test_version_works_without_the_sub_commands(capsys):
    from appliance import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"framewright {__version__}"


def test_trusted_update_keys_revocation_and_the_https_certificate(tmp_path, capsys):
    from appliance.service.tls import fingerprint
    from appliance.updates.keys import TrustStore, keygen

    _, pub, kid = keygen(tmp_path / "office")
    assert _provision(tmp_path, "--camera", "sim", "--trust-key", str(pub)) == 0
    out = capsys.readouterr().out
    etc = tmp_path / "etc/framewright"
    assert bytes.fromhex(kid) in TrustStore.load(etc / "keys").keys
    cert = etc / "tls/box.crt"
    assert f"SHA-256 {fingerprint(etc / 'tls/ca.crt')}" in out  # what phones trust once
    assert _mode(etc / "tls/box.key") in (0o600, 0o640)
    before = cert.read_bytes()
    assert _provision(tmp_path, "--revoke-key", kid) == 0
    assert cert.read_bytes() == before  # kept: not expiring, same names
    assert bytes.fromhex(kid) in TrustStore.load(etc / "keys").revoked
    _provision(tmp_path, "--rotate-tls")
    assert cert.read_bytes() != before
