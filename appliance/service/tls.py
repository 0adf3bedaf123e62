"""The box's self-signed TLS certificate: made once, its SHA-256 fingerprint shown to the crew.

A phone trusts it once (README, "Crew phones"): compare the fingerprint printed by
`framewright provision` (and shown on /health) with the one the browser shows.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from appliance.errors import BadInputError

DEFAULT_TLS_DIR = Path("/etc/framewright/tls")
CERT_NAME, KEY_NAME = "box.crt", "box.key"


def make_certificate(folder: Path, names: list[str] | None = None,
                     addresses: list[str] | None = None, days: int = 3650) -> tuple[Path, Path]:
    """Write folder/box.crt and folder/box.key (mode 600): ECDSA P-256, self-signed."""
    folder.mkdir(parents=True, exist_ok=True)
    host = socket.gethostname()
    names = names or [host, f"{host}.local", "localhost"]
    sans: list[x509.GeneralName] = [x509.DNSName(n) for n in dict.fromkeys(names)]
    for a in addresses or ["127.0.0.1"]:
        sans.append(x509.IPAddress(ipaddress.ip_address(a)))
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0][:64]),
                         x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Framewright appliance")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    cert_path, key_path = folder / CERT_NAME, folder / KEY_NAME
    fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key.private_bytes(serialization.Encoding.PEM,
                                  serialization.PrivateFormat.PKCS8,
                                  serialization.NoEncryption()))
    os.chmod(key_path, 0o600)
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return cert_path, key_path


def fingerprint(cert_path: Path) -> str:
    """SHA-256 fingerprint as browsers show it: AB:CD:..."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    except (OSError, ValueError) as exc:
        raise BadInputError(cert_path, f"not a readable PEM certificate: {exc}") from None
    return ":".join(f"{b:02X}" for b in cert.fingerprint(hashes.SHA256()))


def box_certificate(cert: Path | None, key: Path | None, fallback_dir: Path,
                    addresses: list[str] | None = None) -> tuple[Path, Path]:
    """The configured certificate, else /etc/framewright/tls/, else one made in fallback_dir."""
    if cert is not None:
        if key is None:
            raise BadInputError(cert, "service.http.tls_key is needed with tls_cert")
        return cert, key
    for folder in (DEFAULT_TLS_DIR, fallback_dir):
        if (folder / CERT_NAME).exists() and (folder / KEY_NAME).exists():
            return folder / CERT_NAME, folder / KEY_NAME
    return make_certificate(fallback_dir, addresses=addresses)


@dataclass(frozen=True)
class Tls:
    """What uvicorn serves HTTPS with, and the fingerprint the crew compares."""

    cert: Path
    key: Path
    fingerprint: str


def is_loopback(host: str) -> bool:
    """Whether a bind address is loopback only (plain HTTP is allowed there)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def tls_for(http: Any, host: str, state_dir: Path) -> Tls | None:
    """HTTPS for this bind address: always with tls=on, never with off, auto = not loopback."""
    if http.tls == "off" or (http.tls == "auto" and is_loopback(host)):
        return None
    addresses = ["127.0.0.1"]
    try:
        if not ipaddress.ip_address(host).is_unspecified:
            addresses.append(host)
    except ValueError:
        pass
    cert, key = box_certificate(http.tls_cert, http.tls_key, state_dir / "tls",
                                list(dict.fromkeys(addresses)))
    return Tls(cert, key, fingerprint(cert))
