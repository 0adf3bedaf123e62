"""Ed25519 keys: the office's signing keys, and the box's trusted keys, each for its roles,
with a revocation list; key lists delivered in-band, signed by a root key.

A keys folder holds ``root-*.pub`` (root keys: they sign key lists only), ``<role>-*.pub``
(a key for one role: design, config, software, model) and, from before roles, plain ``*.pub``
(trusted for designs and site configurations only, never software), plus ``revoked``. Key lists
(`keys` bundles, signed by a root key) add keys for roles, a new root key (rotation) and
revocations; a box keeps them in its keysets folder and re-verifies the chain at every load.
"""

from __future__ import annotations

import hashlib
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from appliance.errors import BadInputError

#: the box's trusted keys (written by `framewright provision`)
DEFAULT_KEYS_DIR = Path("/etc/framewright/keys")
REVOKED_FILE = "revoked"
ROLES = ("root", "design", "config", "software", "model")
#: what a plain *.pub (a key trusted before roles existed) may sign
LEGACY_ROLES = frozenset({"design", "config"})


def key_id(public: Ed25519PublicKey) -> bytes:
    """8 bytes naming a public key: the start of the SHA-256 of its raw form."""
    raw = public.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).digest()[:8]


def keygen(out: Path, name: str = "office") -> tuple[Path, Path, str]:
    """Write OUT/NAME.key (mode 600) and OUT/NAME.pub; refuses to overwrite a key."""
    out.mkdir(parents=True, exist_ok=True)
    key_path, pub_path = out / f"{name}.key", out / f"{name}.pub"
    private = Ed25519PrivateKey.generate()
    pem = private.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    try:
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise BadInputError(key_path, "exists; refusing to overwrite a signing key") from None
    with os.fdopen(fd, "wb") as f:
        f.write(pem)
    os.chmod(key_path, 0o600)
    public = private.public_key()
    pub_path.write_bytes(public.public_bytes(serialization.Encoding.PEM,
                                             serialization.PublicFormat.SubjectPublicKeyInfo))
    return key_path, pub_path, key_id(public).hex()


def load_private(path: Path) -> Ed25519PrivateKey:
    """The office's signing key (PEM, PKCS#8); refused if others can read it."""
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
        data = path.read_bytes()
    except OSError as exc:
        raise BadInputError(path, f"cannot read the signing key: {exc.strerror or exc}") from None
    if mode & 0o077:
        raise BadInputError(path, f"the signing key is readable by group or others (mode "
                                  f"{mode:o}); chmod 600 it")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise BadInputError(path, f"not a PEM private key: {exc}") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise BadInputError(path, "not an Ed25519 key")
    return key


def load_public(path: Path) -> Ed25519PublicKey:
    """One trusted public key (PEM SubjectPublicKeyInfo)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BadInputError(path, f"cannot read the public key: {exc.strerror or exc}") from None
    try:
        key = serialization.load_pem_public_key(data)
    except (ValueError, TypeError) as exc:
        raise BadInputError(path, f"not a PEM public key: {exc}") from None
    if not isinstance(key, Ed25519PublicKey):
        raise BadInputError(path, "not an Ed25519 public key")
    return key


def role_of_file(path: Path) -> frozenset[str]:
    """The roles a key file in a keys folder is trusted for, from its name."""
    prefix = path.stem.split("-", 1)[0]
    return frozenset({prefix}) if prefix in ROLES and "-" in path.stem else LEGACY_ROLES


@dataclass
class TrustStore:
    """The public keys a box accepts bundles from (each for its roles), and revoked key ids."""

    keys: dict[bytes, Ed25519PublicKey] = field(default_factory=dict)
    revoked: set[bytes] = field(default_factory=set)
    source: str = ""
    roles: dict[bytes, frozenset[str]] = field(default_factory=dict)
    keys_version: str | None = None  # the newest key list applied

    def add(self, key: Ed25519PublicKey, roles: frozenset[str] = LEGACY_ROLES) -> bytes:
        """Trust a key for these roles (added to those it has)."""
        kid = key_id(key)
        self.keys[kid] = key
        self.roles[kid] = self.roles.get(kid, frozenset()) | roles
        return kid

    @classmethod
    def load(cls, path: Path) -> TrustStore:
        """A keys folder (*.pub and an optional `revoked` list) or a single .pub file (trusted
        for every role: a desk check); `keysets.load_trust` adds the key lists kept in-band."""
        trust = cls(source=str(path))
        if path.is_file():
            trust.add(load_public(path), frozenset(ROLES))
            return trust
        if not path.is_dir():
            raise BadInputError(path, "no such keys folder or public key")
        for pub in sorted(path.glob("*.pub")):
            trust.add(load_public(pub), role_of_file(pub))
        revoked = path / REVOKED_FILE
        if revoked.exists():
            trust.revoked = read_revoked(revoked)
        return trust

    def check(self, kid: bytes, signature: bytes, message: bytes) -> frozenset[str]:
        """The roles of the key when the signature holds; else ValueError('revoked_key'|
        'wrong_key'|'tampered')."""
        if kid in self.revoked:
            raise ValueError("revoked_key")
        key = self.keys.get(kid)
        if key is None:
            raise ValueError("wrong_key")
        try:
            key.verify(signature, message)
        except InvalidSignature:
            raise ValueError("tampered") from None
        return self.roles.get(kid, LEGACY_ROLES)


def read_revoked(path: Path) -> set[bytes]:
    """Key ids listed one a line (16 hex digits, or a full SHA-256); `#` starts a comment."""
    out: set[bytes] = set()
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        text = line.split("#", 1)[0].strip().lower()
        if not text:
            continue
        try:
            raw = bytes.fromhex(text)
        except ValueError:
            raise BadInputError(path, f"line {no}: not a key id: {text!r}") from None
        if len(raw) not in (8, 32):
            raise BadInputError(path, f"line {no}: a key id has 16 hex digits: {text!r}")
        out.add(raw[:8])
    return out


def revoke(keys_dir: Path, kid: str) -> None:
    """Add a key id to the box's revocation list."""
    with (keys_dir / REVOKED_FILE).open("a", encoding="utf-8") as f:
        f.write(kid.lower() + "\n")
