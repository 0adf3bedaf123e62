"""The box's HTTPS certificate, as phones accept it: a small CA of the box's own and a
server certificate it signs.

iOS 13+ and macOS refuse a TLS server certificate valid for more than 825 days or without the
serverAuth extended key usage, and every browser checks the address typed against the SAN.
So the crew trusts the box's CA once (`/v1/certificate`, README "Crew phones"): ECDSA P-256,
its names constrained to the box's own names and private-network addresses, so that it cannot
vouch for any other site. The server certificate it signs is valid for 397 days, has the
serverAuth EKU and a SAN with the box's host name, its mDNS name (<host>.local), localhost and
every LAN address the box has; `renew` makes a new one, signed by the same CA (no phone needs
to trust anything again), 30 days before it expires or when the box's addresses changed.
"""

from __future__ import annotations

import datetime
import fcntl
import ipaddress
import os
import socket
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from appliance.errors import BadInputError

DEFAULT_TLS_DIR = Path("/etc/framewright/tls")
CERT_NAME, KEY_NAME = "box.crt", "box.key"
CA_CERT, CA_KEY = "ca.crt", "ca.key"
#: a server certificate's life (Apple: at most 825 days; browsers' public limit is 398)
SERVER_DAYS = 397
CA_DAYS = 3650
#: a new server certificate this long before the old one expires
RENEW_BEFORE_DAYS = 30
#: where the box's CA may vouch for an address: loopback, private and link-local networks
PRIVATE_NETS = ("127.0.0.0/8", "10.0.0.0/8", "172.16.0.0/12", "192.168.0.0/16",
                "169.254.0.0/16", "::1/128", "fc00::/7", "fe80::/10")


def box_names(host: str | None = None) -> list[str]:
    """The names a phone reaches the box by: its host name, its mDNS name, localhost."""
    host = (host or socket.gethostname()).split(".")[0] or "framewright"
    return list(dict.fromkeys([host, f"{host}.local", "localhost"]))


def lan_addresses() -> list[str]:
    """The box's IPv4 addresses (every interface that is up), loopback first."""
    found = ["127.0.0.1"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _index, name in socket.if_nameindex():
            try:
                packed = fcntl.ioctl(s.fileno(), 0x8915,  # SIOCGIFADDR
                                     struct.pack("256s", name.encode()[:15]))
            except OSError:
                continue  # no IPv4 address on this interface
            found.append(socket.inet_ntoa(packed[20:24]))
    return list(dict.fromkeys(found))


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key.private_bytes(serialization.Encoding.PEM,
                                  serialization.PrivateFormat.PKCS8,
                                  serialization.NoEncryption()))
    os.chmod(path, 0o600)


def _atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def make_ca(folder: Path, names: list[str]) -> tuple[Path, Path]:
    """folder/ca.crt and folder/ca.key (mode 600): the box's own CA, name-constrained."""
    folder.mkdir(parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"Framewright box CA {names[0]}"[:64]),
                         x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Framewright appliance")])
    now = datetime.datetime.now(datetime.timezone.utc)
    permitted: list[x509.GeneralName] = [x509.DNSName(n) for n in names]
    permitted += [x509.IPAddress(ipaddress.ip_network(n)) for n in PRIVATE_NETS]
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CA_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False,
                                         False), critical=True)
            .add_extension(x509.NameConstraints(permitted_subtrees=permitted,
                                                excluded_subtrees=None), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    _write_key(folder / CA_KEY, key)
    _atomic(folder / CA_CERT, cert.public_bytes(serialization.Encoding.PEM))
    return folder / CA_CERT, folder / CA_KEY


def make_certificate(folder: Path, names: list[str] | None = None,
                     addresses: list[str] | None = None,
                     days: int = SERVER_DAYS) -> tuple[Path, Path]:
    """folder/box.crt and folder/box.key (mode 600): a server certificate with serverAuth and a
    SAN of `names` and `addresses`, signed by folder/ca.crt (made first when missing)."""
    if days > 825:
        raise BadInputError("tls", f"a server certificate of {days} days is refused by phones "
                                   "(at most 825)")
    folder.mkdir(parents=True, exist_ok=True)
    names = list(dict.fromkeys(names or box_names()))
    addresses = list(dict.fromkeys(addresses or lan_addresses()))
    if not ((folder / CA_CERT).exists() and (folder / CA_KEY).exists()):
        make_ca(folder, names)
    ca_cert = x509.load_pem_x509_certificate((folder / CA_CERT).read_bytes())
    ca_key = serialization.load_pem_private_key((folder / CA_KEY).read_bytes(), None)
    assert isinstance(ca_key, ec.EllipticCurvePrivateKey)
    sans: list[x509.GeneralName] = [x509.DNSName(n) for n in names]
    sans += [x509.IPAddress(ipaddress.ip_address(a)) for a in addresses]
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0][:64]),
                         x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Framewright appliance")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(True, False, False, False, False, False, False, False,
                                         False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]),
                           critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    cert_path, key_path = folder / CERT_NAME, folder / KEY_NAME
    tmp_key = folder / f".{KEY_NAME}.new"
    _write_key(tmp_key, key)
    os.replace(tmp_key, key_path)
    _atomic(cert_path, cert.public_bytes(serialization.Encoding.PEM)
            + (folder / CA_CERT).read_bytes())  # the chain: server certificate, then the CA
    return cert_path, key_path


def renewal_reason(cert_path: Path, names: list[str], addresses: list[str],
                   now: datetime.datetime | None = None) -> str | None:
    """Why the server certificate needs replacing (expiring, a name or address missing, made
    before phones' rules), or None."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    except (OSError, ValueError):
        return "no readable certificate"
    now = now or datetime.datetime.now(datetime.timezone.utc)
    left = cert.not_valid_after_utc - now
    if left < datetime.timedelta(days=RENEW_BEFORE_DAYS):
        return f"it expires on {cert.not_valid_after_utc:%Y-%m-%d}"
    if cert.not_valid_after_utc - cert.not_valid_before_utc > datetime.timedelta(days=825):
        return "it is valid for more than 825 days (phones refuse it)"
    try:
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return "it has no serverAuth EKU or no SAN"
    if ExtendedKeyUsageOID.SERVER_AUTH not in eku:
        return "it has no serverAuth EKU"
    have = set(san.get_values_for_type(x509.DNSName)) | {
        str(a) for a in san.get_values_for_type(x509.IPAddress)}
    missing = [n for n in [*names, *addresses] if n not in have]
    return f"it does not name {', '.join(missing)}" if missing else None


def renew(folder: Path, names: list[str] | None = None,
          addresses: list[str] | None = None) -> str | None:
    """Replace folder/box.crt when `renewal_reason` says so (same CA); returns the reason."""
    names = list(dict.fromkeys(names or box_names()))
    addresses = list(dict.fromkeys(addresses or lan_addresses()))
    reason = renewal_reason(folder / CERT_NAME, names, addresses)
    if reason is not None:
        make_certificate(folder, names, addresses)
    return reason


def expiry(cert_path: Path) -> str:
    """The day a certificate expires (YYYY-MM-DD)."""
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    return f"{cert.not_valid_after_utc:%Y-%m-%d}"


def trust_anchor(cert_path: Path) -> bytes:
    """What a phone trusts once: the box's CA next to the certificate (else the certificate)."""
    ca = cert_path.with_name(CA_CERT)
    return ca.read_bytes() if ca.is_file() else cert_path.read_bytes()


def fingerprint(cert_path: Path) -> str:
    """SHA-256 fingerprint as browsers show it: AB:CD:..."""
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    except (OSError, ValueError) as exc:
        raise BadInputError(cert_path, f"not a readable PEM certificate: {exc}") from None
    return ":".join(f"{b:02X}" for b in cert.fingerprint(hashes.SHA256()))


def box_certificate(cert: Path | None, key: Path | None, fallback_dir: Path,
                    addresses: list[str] | None = None) -> tuple[Path, Path]:
    """The configured certificate, else /etc/framewright/tls/ (provisioned, renewed by root),
    else one made and renewed in fallback_dir (a box run without provisioning)."""
    if cert is not None:
        if key is None:
            raise BadInputError(cert, "service.http.tls_key is needed with tls_cert")
        return cert, key
    if (DEFAULT_TLS_DIR / CERT_NAME).exists() and (DEFAULT_TLS_DIR / KEY_NAME).exists():
        return DEFAULT_TLS_DIR / CERT_NAME, DEFAULT_TLS_DIR / KEY_NAME
    renew(fallback_dir, addresses=addresses)
    return fallback_dir / CERT_NAME, fallback_dir / KEY_NAME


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
    addresses = lan_addresses()
    try:
        if not ipaddress.ip_address(host).is_unspecified:
            addresses.append(host)
    except ValueError:
        pass
    cert, key = box_certificate(http.tls_cert, http.tls_key, state_dir / "tls",
                                list(dict.fromkeys(addresses)))
    return Tls(cert, key, fingerprint(cert))
