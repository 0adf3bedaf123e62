"""Key lists delivered in-band: a `keys` bundle, signed by a root key the box trusts, adds keys
for roles (a new software key, a new root key: rotation) and revokes key ids.

The box keeps every key list it accepted in its keysets folder and re-verifies the chain at
every load, oldest first: each list must be signed by a root key trusted (and not revoked) after
the lists before it, and carry a higher version. A list that fails stops the chain there.
"""

from __future__ import annotations

import datetime
import json
import logging
import os
import re
import tempfile
from pathlib import Path

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.updates.bundle import SigningRole, Verified, verify, version_key
from appliance.updates.errors import BundleRefused
from appliance.updates.keys import TrustStore, key_id, load_public
from appliance.updates.slots import fsync_dir

log = logging.getLogger(__name__)

KEYS_FILE = "keys.json"
#: kept key lists are re-verified as of their receipt (their expiry was checked then)
_LONG_AGO = datetime.datetime(2000, 1, 1, tzinfo=datetime.timezone.utc)


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class KeyEntry(_M):
    """One key the list adds, and the role it may sign."""

    role: SigningRole
    public: str = Field(..., max_length=2000, description="PEM SubjectPublicKeyInfo (Ed25519)")


class KeyList(_M):
    """What a keys bundle carries."""

    keys: tuple[KeyEntry, ...] = Field((), max_length=64)
    revoke: tuple[str, ...] = Field((), max_length=256)


def key_list_bytes(add: list[tuple[str, Path]], revoke: list[str]) -> bytes:
    """keys.json for `bundle create --keys`: (role, public key file) pairs and key ids."""
    entries = []
    for role, pub in add:
        load_public(pub)  # a clear error for a file that is not a public key
        entries.append(KeyEntry(role=role, public=pub.read_text(encoding="utf-8")))  # type: ignore[arg-type]
    for kid in revoke:
        if not re.fullmatch(r"[0-9a-fA-F]{16}", kid):
            raise BundleRefused("--revoke", "malformed", f"{kid!r} is not a key id (16 hex digits)")
    data = KeyList(keys=tuple(entries), revoke=tuple(k.lower() for k in revoke))
    return json.dumps(data.model_dump(mode="json"), indent=1).encode()


def read_key_list(verified: Verified, name: str) -> KeyList:
    """The key list in a verified keys bundle; BundleRefused('malformed') when it is not one."""
    data = verified.data("keys")
    try:
        found = KeyList.model_validate_json(data or b"")
        for entry in found.keys:
            key = serialization.load_pem_public_key(entry.public.encode())
            if not isinstance(key, Ed25519PublicKey):
                raise ValueError("not an Ed25519 key")
    except (ValidationError, ValueError, TypeError) as exc:
        raise BundleRefused(name, "malformed", f"{KEYS_FILE}: {str(exc).splitlines()[0]}") from None
    return found


def apply(trust: TrustStore, verified: Verified, name: str) -> KeyList:
    """Add a verified key list's keys and revocations to `trust`."""
    found = read_key_list(verified, name)
    for entry in found.keys:
        trust.add(load_pem(entry.public), frozenset({entry.role}))
    trust.revoked |= {bytes.fromhex(k) for k in found.revoke}
    trust.keys_version = verified.manifest.version
    return found


def kept(folder: Path) -> list[Path]:
    """The key lists kept in a folder, oldest version first."""
    files = [p for p in folder.glob("keys-*.fwb") if p.is_file()]
    return sorted(files, key=lambda p: version_key(p.stem.split("-", 1)[1]))


def load_trust(keys_dir: Path, keysets: Path | None) -> TrustStore:
    """The keys folder's trust (`TrustStore.load`), then the key lists kept in `keysets`."""
    trust = TrustStore.load(keys_dir)
    if keysets is not None and keysets.is_dir():
        apply_kept(trust, keysets)
    return trust


def apply_kept(trust: TrustStore, folder: Path) -> None:
    """Re-verify and apply the kept chain of key lists, oldest first."""
    for path in kept(folder):
        try:
            verified = verify(path, trust, now=_LONG_AGO, name=str(path))
            if verified.manifest.kind != "keys":
                raise BundleRefused(path, "malformed", "not a keys bundle")
            if trust.keys_version is not None and \
                    version_key(verified.manifest.version) <= version_key(trust.keys_version):
                raise BundleRefused(path, "older", "not newer than the key list before it")
            apply(trust, verified, str(path))
        except BundleRefused as exc:
            log.error("key list chain stops: %s", exc.one_line())
            return


def keep(folder: Path, verified: Verified, data: bytes) -> Path:
    """Store an accepted key list (atomically, fsynced) as keys-<version>.fwb."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o750)  # root's updater re-verifies the chain as a member of the group
    final = folder / f"keys-{verified.manifest.version}.fwb"
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".keys-")
    os.fchmod(fd, 0o640)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)
    fsync_dir(folder)
    return final


def describe(found: KeyList) -> str:
    """One line: what a key list changes."""
    added = [f"{e.role} {key_id(load_pem(e.public)).hex()}" for e in found.keys]
    parts = ([f"adds {', '.join(added)}"] if added else []) + (
        [f"revokes {', '.join(found.revoke)}"] if found.revoke else [])
    return "; ".join(parts) or "changes nothing"


def load_pem(text: str) -> Ed25519PublicKey:
    """An Ed25519 public key from PEM text."""
    key = serialization.load_pem_public_key(text.encode())
    assert isinstance(key, Ed25519PublicKey)
    return key
