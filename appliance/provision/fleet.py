"""Provision step: this box's identity on the fleet broker (client key and certificate).

With ``--fleet-broker`` the site file gets a ``fleet:`` section (site, cell, broker) and
/etc/framewright/fleet/ gets ``box.key`` (made here, readable by root and the service's group
only) and ``box.csr``, a certificate signing request for ``<site>.<cell>`` that the office signs
with `framewright fleet sign` (the CA key never leaves the office). ``--fleet-ca`` installs the
CA certificate (``ca.crt``; a CA key beside it is never read) and ``--fleet-cert`` the signed
``box.crt`` once it is back, after checking it is this box's key and name.
"""

from __future__ import annotations

import argparse
import grp
import os
from pathlib import Path
from typing import Any

import yaml

from appliance.errors import BadInputError
from appliance.provision.core import Provision

SERVICE_GROUP = "framewright"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags for the fleet link (all optional: a box works alone)."""
    g = p.add_argument_group("fleet (MQTT)")
    g.add_argument("--fleet-broker", help="HOST[:PORT] of the site's or office's MQTT broker")
    g.add_argument("--fleet-site", help="site id in topics (default: the site name)")
    g.add_argument("--fleet-cell", help="this table's id within the site (default cell1)")
    g.add_argument("--fleet-ca", help="the fleet CA's certificate (ca.crt, or a folder holding "
                   "it; ca.key stays in the office and is never read)")
    g.add_argument("--fleet-cert", help="the box.crt the office signed from this box's box.csr")


def _broker(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":") if text.count(":") == 1 else (text, "", "")
    try:
        return host or text, int(port) if port else 8883
    except ValueError:
        raise BadInputError("--fleet-broker", f"{text!r} is not HOST[:PORT]") from None


def _share_with_service(path: Any) -> None:
    """Key readable by the service's group (root:framewright 0640) when that group exists."""
    try:
        os.chown(path, 0, grp.getgrnam(SERVICE_GROUP).gr_gid)
        os.chmod(path, 0o640)
    except (KeyError, PermissionError):
        os.chmod(path, 0o600)


def _csr(key_path: Path, common_name: str) -> bytes:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import NameOID

    key = serialization.load_pem_private_key(key_path.read_bytes(), None)
    csr = (x509.CertificateSigningRequestBuilder()
           .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
           .sign(key, hashes.SHA256()))  # type: ignore[arg-type]
    return csr.public_bytes(serialization.Encoding.PEM)


def _ca_cert(text: str) -> bytes:
    """The CA certificate's PEM from --fleet-ca (a file, or a folder with ca.crt)."""
    from cryptography import x509

    path = Path(text)
    if path.is_dir():
        path = path / "ca.crt"
    try:
        data = path.read_bytes()
        cert = x509.load_pem_x509_certificate(data)
    except (OSError, ValueError) as exc:
        raise BadInputError(path, f"not the fleet CA's certificate: {exc}") from None
    basic = cert.extensions.get_extension_for_class(x509.BasicConstraints).value
    if not basic.ca:
        raise BadInputError(path, "not a CA certificate")
    return data


def _checked_cert(text: str, key_path: Path, user: str, ca_pem: bytes | None) -> bytes:
    """The signed box.crt from --fleet-cert, if it is for this box's key and name."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives import serialization
    from cryptography.x509.oid import NameOID

    path = Path(text)
    try:
        data = path.read_bytes()
        cert = x509.load_pem_x509_certificate(data)
    except (OSError, ValueError) as exc:
        raise BadInputError(path, f"not a certificate: {exc}") from None
    key = serialization.load_pem_private_key(key_path.read_bytes(), None)
    spki = serialization.PublicFormat.SubjectPublicKeyInfo
    if (cert.public_key().public_bytes(serialization.Encoding.PEM, spki)
            != key.public_key().public_bytes(serialization.Encoding.PEM, spki)):
        raise BadInputError(path, f"not signed for this box's key {key_path}")
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    if not names or names[0].value != user:
        got = names[0].value if names else "no name"
        raise BadInputError(path, f"made for {got!r}, this box is {user!r}")
    if ca_pem is not None:
        ca = x509.load_pem_x509_certificate(ca_pem)
        try:
            cert.verify_directly_issued_by(ca)
        except (ValueError, TypeError, InvalidSignature):
            raise BadInputError(path, "not signed by the fleet CA in ca.crt") from None
    return data


def run(ctx: Provision) -> list[str]:
    """Write the fleet section, this box's key and request, and its certificate (idempotent)."""
    from appliance.fleet.certs import box_user, new_key, write_key
    from appliance.fleet.settings import site_id

    args = ctx.args
    site = ctx.data.get("site", {})
    fleet = dict(site.get("fleet") or {})
    if not args.fleet_broker and not fleet.get("enabled"):
        return []
    if args.fleet_broker:
        host, port = _broker(args.fleet_broker)
        fleet["broker"] = {**(fleet.get("broker") or {}), "host": host, "port": port}
    fleet["enabled"] = True
    fleet["site"] = args.fleet_site or fleet.get("site") or site_id(None, site.get("site_name", ""))
    fleet["cell"] = args.fleet_cell or fleet.get("cell") or "cell1"
    folder = ctx.etc / "fleet"
    fleet["broker"] = {**(fleet.get("broker") or {}), "tls": {
        "enabled": True, "ca_file": str(ctx.on_box(folder / "ca.crt")),
        "cert_file": str(ctx.on_box(folder / "box.crt")),
        "key_file": str(ctx.on_box(folder / "box.key"))}}
    site["fleet"] = fleet
    ctx.write(ctx.etc / "site.yaml", "# Framewright site configuration, written by `framewright "
              "provision` (keys: README).\n" + yaml.safe_dump(site, sort_keys=False), 0o644,
              replace=True)
    user = box_user(fleet["site"], fleet["cell"])
    lines = [f"fleet: {user} on {fleet['broker']['host']}:{fleet['broker']['port']}"]
    ca_pem = _ca_cert(args.fleet_ca) if args.fleet_ca else None
    if ca_pem is not None:
        ctx.write(folder / "ca.crt", ca_pem.decode(), 0o644, replace=True)
    elif (folder / "ca.crt").is_file():
        ca_pem = (folder / "ca.crt").read_bytes()
    key_path = folder / "box.key"
    if not key_path.is_file():
        write_key(new_key(), key_path)
        _share_with_service(key_path)
        ctx.changed.append(key_path)
    if args.fleet_cert:
        cert = _checked_cert(args.fleet_cert, key_path, user, ca_pem)
        ctx.write(folder / "box.crt", cert.decode(), 0o644, replace=True)
        return lines + [f"fleet certificate: {ctx.on_box(folder / 'box.crt')} (installed)"]
    if (folder / "box.crt").is_file():
        ctx.kept.append(folder / "box.crt")
        return lines + [f"fleet certificate: {ctx.on_box(folder / 'box.crt')} (kept)"]
    ctx.write(folder / "box.csr", _csr(key_path, user).decode(), 0o644, replace=True)
    return lines + [f"fleet: send {ctx.on_box(folder / 'box.csr')} to the office (framewright "
                    f"fleet sign box.csr --cell {fleet['site']}/{fleet['cell']}); then provision "
                    "again with --fleet-cert box.crt" + ("" if ca_pem else " --fleet-ca ca.crt")]
