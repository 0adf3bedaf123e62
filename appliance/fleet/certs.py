"""The fleet's certificates with `cryptography`: an office CA, the broker's server certificate,
and one client certificate per box (its common name is the broker user ``<site>.<cell>``)."""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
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
    write_crl(out_dir, [])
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
        if server_names:  # the broker also needs the revocation list (crlfile)
            write_crl(ca_dir, revoked_serials(ca_dir), out_dir / "crl.pem")
    return issued


#: a box's user name: ``<site>.<cell>`` (no other dot: office users have none)
BOX_CN = re.compile(r"^([A-Za-z0-9_-]{1,64})\.([A-Za-z0-9_-]{1,64})$")


def sign_csr(ca_dir: Path, csr_file: Path, out: Path, cell: tuple[str, str] | None = None) -> Path:
    """The office signs a box's certificate signing request as a client certificate.

    The subject is set here, never copied: ``<site>.<cell>`` from ``cell`` (a request naming
    another common name is refused), or the request's own common name when it is a box's name.
    Only the public key comes from the request; office and broker names are refused."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    ca_key, ca_cert = _load_ca(ca_dir)
    try:
        csr = x509.load_pem_x509_csr(csr_file.read_bytes())
    except (OSError, ValueError) as exc:
        raise FleetInputError(csr_file, f"not a certificate signing request: {exc}") from None
    if not csr.is_signature_valid:
        raise FleetInputError(csr_file, "the request's signature does not verify")
    names = csr.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    asked = str(names[0].value) if len(names) == 1 else ""
    want = box_user(*cell) if cell is not None else asked
    if not BOX_CN.match(want):
        raise FleetInputError(csr_file, f"common name {asked!r} is not a box's <site>.<cell>; "
                              "boxes get only their own name (give --cell SITE/CELL)")
    if asked != want:
        raise FleetInputError(csr_file, f"the request asks for {asked!r}, not {want!r}")
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(want)).issuer_name(ca_cert.subject)
            .public_key(csr.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=365 * YEARS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_cert(cert, out)
    return out


def write_crl(ca_dir: Path, revoked: list[int], out: Path | None = None) -> Path:
    """The CA's certificate revocation list (``crl.pem`` in ``ca_dir``, and a copy at ``out``).

    Valid for the CA's lifetime: the broker refuses every client once its CRL has expired."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    ca_key, ca_cert = _load_ca(ca_dir)
    now = dt.datetime.now(dt.timezone.utc)
    builder = (x509.CertificateRevocationListBuilder().issuer_name(ca_cert.subject)
               .last_update(now - dt.timedelta(minutes=5))
               .next_update(now + dt.timedelta(days=365 * YEARS)))
    for serial in sorted(set(revoked)):
        builder = builder.add_revoked_certificate(
            x509.RevokedCertificateBuilder().serial_number(serial).revocation_date(now).build())
    crl = builder.sign(ca_key, hashes.SHA256())
    for path in (ca_dir / "crl.pem", out):
        if path is not None:
            _write_cert(crl, path)
    return out or ca_dir / "crl.pem"


def revoked_serials(ca_dir: Path) -> list[int]:
    """Serial numbers already on the CA's revocation list."""
    from cryptography import x509

    path = ca_dir / "crl.pem"
    if not path.is_file():
        return []
    try:
        crl = x509.load_pem_x509_crl(path.read_bytes())
    except ValueError as exc:
        raise FleetInputError(path, f"not a revocation list: {exc}") from None
    return [r.serial_number for r in crl]


def revoke(ca_dir: Path, cert_file: Path, out: Path | None = None) -> tuple[str, Path]:
    """Put a certificate the CA issued on its revocation list; (its common name, the CRL)."""
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    _ca_key, ca_cert = _load_ca(ca_dir)
    try:
        cert = x509.load_pem_x509_certificate(cert_file.read_bytes())
    except (OSError, ValueError) as exc:
        raise FleetInputError(cert_file, f"not a certificate: {exc}") from None
    if cert.issuer != ca_cert.subject:
        raise FleetInputError(cert_file, "not issued by this fleet CA")
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    who = str(names[0].value) if names else "?"
    return who, write_crl(ca_dir, [*revoked_serials(ca_dir), cert.serial_number], out)


def box_user(site: str, cell: str) -> str:
    """The broker user name (certificate common name) of a cell."""
    return f"{site}.{cell}"
