"""`framewright provision --fleet-broker ...`: the box's fleet identity, idempotently. The box
makes its own key and a request; the office signs it; the CA key never comes to the box."""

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


def _office(tmp_path: Path) -> tuple[Path, Path]:
    """The office CA folder, and what the field engineer carries: ca.crt alone."""
    ca = make_ca(tmp_path / "office-ca")
    carried = tmp_path / "usb"
    carried.mkdir()
    (carried / "ca.crt").write_bytes(ca.cert.read_bytes())
    return ca.cert.parent, carried / "ca.crt"


def test_the_box_makes_its_key_the_office_signs_and_provision_installs_it(
        tmp_path: Path, capsys) -> None:
    ca_dir, ca_crt = _office(tmp_path)
    root = tmp_path / "root"
    assert _provision(root, "--site-name", "Hall 3", "--fleet-broker", "broker.local:8883",
                      "--fleet-cell", "table2", "--fleet-ca", str(ca_crt)) == 0
    folder = root / "etc/framewright/fleet"
    assert "fleet sign box.csr --cell Hall-3/table2" in capsys.readouterr().out
    assert (folder / "box.key").stat().st_mode & 0o077 in (0, 0o040)
    assert (folder / "ca.crt").read_bytes() == ca_crt.read_bytes()
    fleet_key = (ca_dir / "ca.key").read_bytes()  # the box's own HTTPS CA key may be there
    assert not [p for p in root.rglob("*") if p.is_file() and p.read_bytes() == fleet_key]
    assert main(["fleet", "sign", str(folder / "box.csr"), "--ca", str(ca_dir), "--cell",
                 "Hall-3/table2", "--out", str(tmp_path / "box.crt")]) == 0
    assert _provision(root, "--fleet-cert", str(tmp_path / "box.crt")) == 0
    cert = x509.load_pem_x509_certificate((folder / "box.crt").read_bytes())
    assert cert.subject.rfc4514_string().startswith("CN=Hall-3.table2")
    site = yaml.safe_load((root / "etc/framewright/site.yaml").read_text())
    config = AppConfig.model_validate(site)
    assert config.fleet.enabled and config.fleet.cell == "table2"
    assert config.fleet.broker.host == "broker.local"
    assert str(config.fleet.broker.tls.cert_file) == "/etc/framewright/fleet/box.crt"
    before = (folder / "box.crt").read_bytes(), (folder / "box.key").read_bytes()
    assert _provision(root) == 0  # again: nothing replaced
    assert ((folder / "box.crt").read_bytes(), (folder / "box.key").read_bytes()) == before


def test_a_certificate_for_another_key_or_box_is_not_installed(tmp_path: Path, capsys) -> None:
    ca_dir, ca_crt = _office(tmp_path)
    root = tmp_path / "root"
    assert _provision(root, "--fleet-broker", "10.0.0.5", "--fleet-site", "yard",
                      "--fleet-ca", str(ca_crt)) == 0
    assert main(["fleet", "issue", "--ca", str(ca_dir), "--cell", "yard/cell1", "--out",
                 str(tmp_path / "other")]) == 0  # right name, another key
    capsys.readouterr()
    assert _provision(root, "--fleet-cert", str(tmp_path / "other/box.crt")) == 2
    assert "not signed for this box's key" in capsys.readouterr().err
    assert not (root / "etc/framewright/fleet/box.crt").exists()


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
