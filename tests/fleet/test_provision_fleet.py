"""`framewright provision --fleet-broker ...`: the box's fleet identity, idempotently."""

from __future__ import annotations

from pathlib import Path

import yaml
from cryptography import x509

from appliance.cli import main
from appliance.config import AppConfig
from appliance.fleet.certs import make_ca


def _provision(root: Path, *flags: str) -> int:
    return main(["provision", "--root", str(root), "--hostname", "box-7", "--camera", "sim",
                 *flags])


def test_provision_with_the_office_ca_writes_a_signed_box_certificate(tmp_path: Path) -> None:
    ca = make_ca(tmp_path / "office-ca")
    root = tmp_path / "root"
    assert _provision(root, "--site-name", "Hall 3", "--fleet-broker", "broker.local:8883",
                      "--fleet-cell", "table2", "--fleet-ca", str(ca.cert.parent)) == 0
    folder = root / "etc/framewright/fleet"
    cert = x509.load_pem_x509_certificate((folder / "box.crt").read_bytes())
    assert cert.subject.rfc4514_string().startswith("CN=Hall-3.table2")
    assert (folder / "box.key").stat().st_mode & 0o077 in (0, 0o040)
    site = yaml.safe_load((root / "etc/framewright/site.yaml").read_text())
    config = AppConfig.model_validate(site)
    assert config.fleet.enabled and config.fleet.cell == "table2"
    assert config.fleet.broker.host == "broker.local"
    assert str(config.fleet.broker.tls.cert_file) == "/etc/framewright/fleet/box.crt"
    before = (folder / "box.crt").read_bytes()
    assert _provision(root) == 0  # again: nothing replaced
    assert (folder / "box.crt").read_bytes() == before


def test_provision_without_the_ca_writes_a_request_the_office_signs(tmp_path: Path,
                                                                    capsys) -> None:
    root = tmp_path / "root"
    assert _provision(root, "--fleet-broker", "10.0.0.5", "--fleet-site", "yard") == 0
    folder = root / "etc/framewright/fleet"
    assert (folder / "box.key").is_file() and (folder / "box.csr").is_file()
    assert "send /etc/framewright/fleet/box.csr to the office" in capsys.readouterr().out
    ca = make_ca(tmp_path / "office-ca")
    assert main(["fleet", "sign", str(folder / "box.csr"), "--ca", str(ca.cert.parent),
                 "--out", str(folder / "box.crt")]) == 0
    cert = x509.load_pem_x509_certificate((folder / "box.crt").read_bytes())
    assert "CN=yard.cell1" in cert.subject.rfc4514_string()


def test_a_box_without_fleet_flags_gets_no_fleet_section(tmp_path: Path) -> None:
    assert _provision(tmp_path) == 0
    site = yaml.safe_load((tmp_path / "etc/framewright/site.yaml").read_text())
    assert "fleet" not in site
