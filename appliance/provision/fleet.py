"""Provision step: this box's identity on the fleet broker (client key and certificate).

With ``--fleet-broker`` the site file gets a ``fleet:`` section (site, cell, broker) and
/etc/framewright/fleet/ gets ``box.key`` (readable by root and the service's group only),
``box.crt`` (common name ``<site>.<cell>``, the broker user the ACL names) and ``ca.crt``, signed
by the office CA folder given with ``--fleet-ca``. Without the CA the key and a certificate
signing request (``box.csr``) are written and the step says how to finish.
"""

from __future__ import annotations

import argparse
import grp
import os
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
    g.add_argument("--fleet-ca", help="office CA folder (ca.key, ca.crt) to sign this box's "
                   "certificate; without it a CSR is written for the office to sign")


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


def _csr(key_path: Any, common_name: str) -> bytes:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import NameOID

    key = serialization.load_pem_private_key(key_path.read_bytes(), None)
    csr = (x509.CertificateSigningRequestBuilder()
           .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
           .sign(key, hashes.SHA256()))  # type: ignore[arg-type]
    return csr.public_bytes(serialization.Encoding.PEM)


def run(ctx: Provision) -> list[str]:
    """Write the fleet section and this box's certificate (idempotent)."""
    from appliance.fleet.certs import box_user, provision_box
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
    if (folder / "box.crt").is_file():
        ctx.kept.append(folder / "box.crt")
        return lines + [f"fleet certificate: {ctx.on_box(folder / 'box.crt')} (kept)"]
    if args.fleet_ca:
        from pathlib import Path

        issued = provision_box(folder, fleet["site"], fleet["cell"], Path(args.fleet_ca))
        _share_with_service(issued.key)
        ctx.changed += [issued.key, issued.cert]
        return lines + [f"fleet certificate: {ctx.on_box(issued.cert)} (new, signed by the CA)"]
    from appliance.fleet.certs import new_key, write_key

    key_path = folder / "box.key"
    if not key_path.is_file():
        write_key(new_key(), key_path)
        _share_with_service(key_path)
        ctx.changed.append(key_path)
    ctx.write(folder / "box.csr", _csr(key_path, user).decode(), 0o644, replace=True)
    return lines + [f"fleet: send {ctx.on_box(folder / 'box.csr')} to the office; put the signed "
                    f"box.crt and the CA's ca.crt into {ctx.on_box(folder)}"]
