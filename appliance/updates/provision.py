"""Provision step: the box's trusted update keys (and revocations) and its TLS certificate.

``--trust-key office.pub`` copies an office public key into /etc/framewright/keys/ (named by
its key id), ``--revoke-key ID`` adds a key id to keys/revoked, and on first run (or with
``--rotate-tls``) /etc/framewright/tls/box.crt and box.key are made; the certificate's
SHA-256 fingerprint is printed so that a crew phone can check it once (README).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from appliance.provision.core import Provision


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags for field updates and HTTPS."""
    g = p.add_argument_group("field updates and HTTPS")
    g.add_argument("--trust-key", type=Path, action="append", default=[],
                   help="an office public key (office.pub) whose bundles this box accepts")
    g.add_argument("--revoke-key", action="append", default=[],
                   help="a key id (16 hex digits) whose bundles are refused from now on")
    g.add_argument("--rotate-tls", action="store_true",
                   help="make a new TLS certificate (phones must trust it again)")


def run(ctx: Provision) -> list[str]:
    """Keys and certificate (idempotent)."""
    from appliance.provision.fleet import _share_with_service
    from appliance.service.tls import CERT_NAME, fingerprint, make_certificate
    from appliance.updates.keys import REVOKED_FILE, key_id, load_public, read_revoked

    lines: list[str] = []
    keys = ctx.etc / "keys"
    keys.mkdir(parents=True, exist_ok=True)
    for pub in ctx.args.trust_key:
        key = load_public(pub)
        kid = key_id(key).hex()
        ctx.write(keys / f"{kid}.pub", pub.read_text(encoding="utf-8"), 0o644)
        lines.append(f"trusted update key {kid} ({pub.name})")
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
        lines.append("no trusted update key yet: bundles are refused until "
                     "`framewright provision --trust-key office.pub`")
    tls = ctx.etc / "tls"
    if (tls / CERT_NAME).exists() and not ctx.args.rotate_tls:
        ctx.kept.append(tls / CERT_NAME)
    else:
        host = ctx.args.hostname
        cert, key_path = make_certificate(tls, names=[host, f"{host}.local", "localhost"])
        _share_with_service(key_path)
        ctx.changed.extend([cert, key_path])
    lines.append(f"HTTPS certificate {ctx.on_box(tls / CERT_NAME)}: SHA-256 "
                 f"{fingerprint(tls / CERT_NAME)}")
    return lines
