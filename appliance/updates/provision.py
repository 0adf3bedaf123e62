"""Provision step: the box's trusted update keys (and revocations) and its TLS certificate.

``--trust-key [ROLE:]office.pub`` copies an office public key into /etc/framewright/keys/
(``<role>-<key id>.pub``: root, design, config, software, model; a plain ``<key id>.pub``
signs designs and site configurations only), ``--revoke-key ID`` adds a key id to
keys/revoked, /etc/framewright/device-id names this box for bundles made for one device
(``--device-id``, else made once at random), and /etc/framewright/tls/
holds the box's CA (ca.crt, ca.key root-only) and the server certificate it signs (box.crt,
box.key), renewed when it nears expiry or the box's addresses change; the CA's SHA-256
fingerprint is printed so that a crew phone can check it once (README).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from appliance.provision.core import Provision


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags for field updates and HTTPS."""
    g = p.add_argument_group("field updates and HTTPS")
    g.add_argument("--trust-key", action="append", default=[], metavar="[ROLE:]PUB",
                   help="an office public key whose bundles this box accepts, for one role "
                        "(root: signs key lists; design, config, software, model); without "
                        "ROLE: designs and site configurations")
    g.add_argument("--device-id", help="this box's device id (bundles may name it); made once "
                   "at random when not given")
    g.add_argument("--revoke-key", action="append", default=[],
                   help="a key id (16 hex digits) whose bundles are refused from now on")
    g.add_argument("--rotate-tls", action="store_true",
                   help="make a new CA and TLS certificate (phones must trust the box again); "
                        "without it the certificate is renewed, by the same CA, 30 days "
                        "before it expires or when the box's addresses change")


def run(ctx: Provision) -> list[str]:
    """Keys and certificate (idempotent)."""
    from appliance.provision.fleet import _share_with_service
    from appliance.service.tls import (
        CA_CERT,
        CERT_NAME,
        KEY_NAME,
        box_names,
        expiry,
        fingerprint,
        renew,
    )
    from appliance.updates.keys import REVOKED_FILE, ROLES, key_id, load_public, read_revoked

    lines: list[str] = []
    keys = ctx.etc / "keys"
    keys.mkdir(parents=True, exist_ok=True)
    for item in ctx.args.trust_key:
        role, sep, rest = item.partition(":")
        if not sep or role not in ROLES:
            role, rest = "", item
        pub = Path(rest)
        key = load_public(pub)
        kid = key_id(key).hex()
        name = f"{role}-{kid}.pub" if role else f"{kid}.pub"
        ctx.write(keys / name, pub.read_text(encoding="utf-8"), 0o644)
        lines.append(f"trusted update key {kid} ({pub.name}) for "
                     f"{role or 'designs and site configurations'}")
    lines.extend(_device_id(ctx))
    revoked = keys / REVOKED_FILE
    have = read_revoked(revoked) if revoked.exists() else set()
    new = [k.lower() for k in ctx.args.revoke_key if bytes.fromhex(k)[:8] not in have]
    if new:
        text = revoked.read_text(encoding="utf-8") if revoked.exists() else \
            "# key ids whose bundles this box refuses (framewright provision --revoke-key)\n"
        ctx.write(revoked, text + "".join(f"{k}\n" for k in new), 0o644, replace=True)
        lines.append(f"revoked update keys: {', '.join(new)}")
    trusted = sorted(p.stem for p in keys.glob("*.pub"))
    if not trusted:
        lines.append("no trusted update key yet: bundles are refused until `framewright "
                     "provision --trust-key ROLE:PUB` (root, design, config, software, model)")
    tls = ctx.etc / "tls"
    if ctx.args.rotate_tls:
        for name in (CERT_NAME, CA_CERT):
            (tls / name).unlink(missing_ok=True)
    reason = renew(tls, names=box_names(ctx.args.hostname))
    if reason is None:
        ctx.kept.append(tls / CERT_NAME)
    else:
        _share_with_service(tls / KEY_NAME)
        ctx.changed.extend([tls / CERT_NAME, tls / KEY_NAME])
        lines.append(f"HTTPS certificate made ({reason})")
    lines.append(f"HTTPS certificate {ctx.on_box(tls / CERT_NAME)}, valid to {expiry(tls / CERT_NAME)}; "
                 f"phones trust the box's CA once ({ctx.on_box(tls / CA_CERT)}, SHA-256 "
                 f"{fingerprint(tls / CA_CERT)})")
    return lines


def _device_id(ctx: Provision) -> list[str]:
    """/etc/framewright/device-id: given, kept, or made once (fw-<12 hex digits>)."""
    import re
    import secrets

    path = ctx.etc / "device-id"
    given = ctx.args.device_id
    if given is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,79}", given):
        from appliance.errors import BadInputError

        raise BadInputError("--device-id", f"{given!r}: letters, digits, . _ - (at most 80)")
    have = path.read_text(encoding="utf-8").strip() if path.exists() else ""
    if given is None and have:
        ctx.kept.append(path)
        return []
    device = given or f"fw-{secrets.token_hex(6)}"
    ctx.write(path, device + "\n", 0o644, replace=True)
    return [f"device id {device} (bundles made for one device name it)"]
