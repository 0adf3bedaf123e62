"""The fleet's certificates with `cryptography`: an office CA, the broker's server certificate,
and one client certificate per box (its common name is the broker user ``<site>.<cell>``)."""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from appliance.fleet.errors import FleetInputError

YEARS = 10


@dataclass(frozen=True)
class Issued:
    """Where a key and its certificate were written."""

    key: Path
    cert: Path


def new_key():  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def write_key(key: object, path: Path) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(serialization.Encoding.PEM,  # type: ignore[attr-defined]
                             serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
    os.chmod(path, 0o600)


def _write_cert(cert: object, path: Path) -> None:
    from cryptography.hazmat.primitives import serialization

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))  # type: ignore[attr-defined]


def _name(common_name: str):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Framewright fleet"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def make_ca(out_dir: Path, name: str = "Framewright fleet CA") -> Issued:
    """A new CA key and self-signed certificate in ``out_dir`` (ca.key mode 600, ca.crt)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    key = new_key()
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(_name(name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=365 * YEARS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False,
                                         False), critical=True)
            .sign(key, hashes.SHA256()))
    issued = Issued(out_dir / "ca.key", out_dir / "ca.crt")
    write_key(key, issued.key)
    _write_cert(cert, issued.cert)
    return issued


def _load_ca(ca_dir: Path):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    try:
        key = serialization.load_pem_private_key((ca_dir / "ca.key").read_bytes(), None)
        cert = x509.load_pem_x509_certificate((ca_dir / "ca.crt").read_bytes())
    except (OSError, ValueError) as exc:
        raise FleetInputError(ca_dir, f"not a fleet CA folder (ca.key, ca.crt): {exc}") from None
    return key, cert


def issue(ca_dir: Path, common_name: str, out_dir: Path, stem: str,
          server_names: tuple[str, ...] = ()) -> Issued:
    """A key and a certificate signed by the CA in ``ca_dir``: a client certificate, or a server
    certificate when ``server_names`` (host names or IP addresses) are given."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca_key, ca_cert = _load_ca(ca_dir)
    key = new_key()
    now = dt.datetime.now(dt.timezone.utc)
    builder = (x509.CertificateBuilder().subject_name(_name(common_name))
               .issuer_name(ca_cert.subject).public_key(key.public_key())
               .serial_number(x509.random_serial_number())
               .not_valid_before(now - dt.timedelta(minutes=5))
               .not_valid_after(now + dt.timedelta(days=365 * YEARS))
               .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True))
    if server_names:
        alt: list[x509.GeneralName] = []
        for host in server_names:
            try:
                alt.append(x509.IPAddress(ipaddress.ip_address(host)))
            except ValueError:
                alt.append(x509.DNSName(host))
        builder = builder.add_extension(x509.SubjectAlternativeName(alt), critical=False)
        usage = ExtendedKeyUsageOID.SERVER_AUTH
    else:
        usage = ExtendedKeyUsageOID.CLIENT_AUTH
    builder = builder.add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
    cert = builder.sign(ca_key, hashes.SHA256())
    issued = Issued(out_dir / f"{stem}.key", out_dir / f"{stem}.crt")
    write_key(key, issued.key)
    _write_cert(cert, issued.cert)
    if out_dir.resolve() != ca_dir.resolve():  # the client needs the CA to check the broker
        (out_dir / "ca.crt").write_bytes((ca_dir / "ca.crt").read_bytes())
    return issued


def sign_csr(ca_dir: Path, csr_file: Path, out: Path) -> Path:
    """The office signs a box's certificate signing request (client certificate, CN kept)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca_key, ca_cert = _load_ca(ca_dir)
    try:
        csr = x509.load_pem_x509_csr(csr_file.read_bytes())
    except (OSError, ValueError) as exc:
        raise FleetInputError(csr_file, f"not a certificate signing request: {exc}") from None
    if not csr.is_signature_valid:
        raise FleetInputError(csr_file, "the request's signature does not verify")
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(csr.subject).issuer_name(ca_cert.subject)
            .public_key(csr.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=365 * YEARS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_cert(cert, out)
    return out


def box_user(site: str, cell: str) -> str:
    """The broker user name (certificate common name) of a cell."""
    return f"{site}.{cell}"


def provision_box(fleet_dir: Path, site: str, cell: str, ca_dir: Path) -> Issued:
    """First boot: this box's client key and certificate in ``fleet_dir`` (box.key, box.crt,
    ca.crt), signed by the office CA handed to the field engineer (idempotent: kept if present)."""
    found = Issued(fleet_dir / "box.key", fleet_dir / "box.crt")
    if found.key.is_file() and found.cert.is_file():
        return found
    return issue(ca_dir, box_user(site, cell), fleet_dir, "box")
