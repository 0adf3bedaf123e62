"""Signed bundles (.fwb): header, manifest, Ed25519 signature, then the payload files.

Layout (big-endian): ``FWB1`` | format u8 | key id 8 bytes | manifest length u32 |
signature length u16 | manifest (JSON) | signature | payload files back to back in manifest
order. The signature covers every byte before it (header and manifest); the manifest holds
each payload file's size and SHA-256. A bundle is verified in that order — signature, then
the manifest (the signing key may sign its role; not expired; for this site or fleet and, when
it names one, this device), then every payload digest — before any byte of the payload is
parsed. Why this format and not TUF metadata: docs/updates-and-the-box.md.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from appliance.updates.errors import BundleRefused
from appliance.updates.keys import TrustStore, key_id

MAGIC = b"FWB1"
FORMAT = 1
HEADER = struct.Struct(">4sB8sIH")
SIGNATURE_LEN = 64
MAX_MANIFEST = 64 * 1024
MAX_BUNDLE = 256 * 1024 * 1024
VERSION_RE = r"^[0-9]{1,9}(\.[0-9]{1,9}){0,3}$"
NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,119}$"
#: what a bundle carries; #: the file roles inside it
Kind = Literal["design", "config", "package", "keys", "model"]
Role = Literal["design", "config", "package", "keys", "model"]
#: the key role that must sign each kind of bundle (a key signs only its roles: keys.py)
KIND_ROLE: dict[str, str] = {"design": "design", "config": "config", "package": "software",
                             "keys": "root", "model": "model"}
SigningRole = Literal["root", "design", "config", "software", "model"]
#: a bundle's life when `bundle create` is given no --expires
DEFAULT_LIFE_DAYS = 30


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Target(_M):
    """Where a bundle may be installed: one site, or every box of a fleet."""

    site: str | None = Field(None, min_length=1, max_length=80)
    fleet: str | None = Field(None, min_length=1, max_length=80)
    device: str | None = Field(None, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,79}$",
                               description="and only the box provisioned with this device id")

    @model_validator(mode="after")
    def _one(self) -> Target:
        if (self.site is None) == (self.fleet is None):
            raise ValueError("target names exactly one of site or fleet")
        return self


class PayloadFile(_M):
    """One file carried by a bundle."""

    name: str = Field(..., pattern=NAME_RE)
    role: Role
    size: int = Field(..., ge=0, le=MAX_BUNDLE)
    sha256: str = Field(..., pattern=r"^[0-9a-f]{64}$")


class Manifest(_M):
    """What a bundle is, for whom, and the digests of its payload."""

    format: Literal[1] = 1
    kind: Kind
    version: str = Field(..., pattern=VERSION_RE, description="dotted numbers, compared as such")
    created: str = Field(..., max_length=40, description="UTC, ISO 8601")
    expires: str = Field(..., max_length=40, description="UTC, ISO 8601; refused after it")
    role: SigningRole = Field(..., description="the key role that signed it (KIND_ROLE)")
    target: Target
    key_id: str = Field(..., pattern=r"^[0-9a-f]{16}$")
    files: tuple[PayloadFile, ...] = Field(..., min_length=1, max_length=16)
    note: str = Field("", max_length=400)

    @model_validator(mode="after")
    def _files(self) -> Manifest:
        names = [f.name for f in self.files]
        if len(set(names)) != len(names):
            raise ValueError("payload file names repeat")
        roles = [f.role for f in self.files]
        if self.kind == "package" and roles != ["package"]:
            raise ValueError("a package bundle holds exactly one .deb")
        if self.kind == "design" and roles.count("design") != 1:
            raise ValueError("a design bundle holds exactly one design file")
        if self.kind == "config" and roles != ["config"]:
            raise ValueError("a config bundle holds exactly one site configuration")
        if self.kind != "package" and "package" in roles:
            raise ValueError("only a package bundle carries a .deb")
        if (self.kind == "model") != ("model" in roles) or (
                self.kind == "model" and (roles not in (["model"], ["model"] * 2)
                                          or not all(n.endswith(".gguf") for n in names))):
            raise ValueError("a model bundle holds a .gguf model and, optionally, its "
                             ".gguf projector, and nothing else")
        if self.kind == "keys" and roles != ["keys"]:
            raise ValueError("a keys bundle holds exactly one key list")
        if KIND_ROLE.get(self.kind) != self.role:
            raise ValueError(f"a {self.kind} bundle is signed by a {KIND_ROLE.get(self.kind)} "
                             f"key, not {self.role}")
        parse_time(self.expires)
        parse_time(self.created)
        return self

    def file(self, role: Role) -> PayloadFile | None:
        """The payload file with this role."""
        return next((f for f in self.files if f.role == role), None)


def parse_time(text: str) -> datetime.datetime:
    """A UTC time from ISO 8601 (a bare YYYY-MM-DD is that day's midnight UTC)."""
    try:
        when = datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"not an ISO 8601 time: {text!r}") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=datetime.timezone.utc)
    return when.astimezone(datetime.timezone.utc)


def iso(when: datetime.datetime) -> str:
    """A UTC time as the manifest writes it."""
    return when.astimezone(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def version_key(version: str) -> tuple[int, ...]:
    """A version as numbers, so that 1.10 > 1.9, 7 > 6 and 4.0 == 4."""
    if not re.match(VERSION_RE, version):
        raise ValueError(f"not a version: {version!r}")
    parts = [int(p) for p in version.split(".")]
    while len(parts) > 1 and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


@dataclass(frozen=True)
class Verified:
    """A bundle whose signature, target, version and every payload digest were checked."""

    manifest: Manifest
    payload: dict[str, bytes]
    sha256: str
    size: int
    raw: bytes = b""  # the whole bundle, as signed (handed on to root's updater)

    def data(self, role: Role) -> bytes | None:
        """The bytes of the payload file with this role."""
        f = self.manifest.file(role)
        return self.payload[f.name] if f is not None else None


def pack(key: Ed25519PrivateKey | None, kind: Kind, version: str, target: Target,
         files: list[tuple[str, Role, bytes]], note: str = "", created: str | None = None,
         expires: str | None = None, role: str | None = None) -> bytes:
    """A bundle's bytes; `key=None` makes an unsigned one (only tests and tools need that).
    `expires` defaults to DEFAULT_LIFE_DAYS after `created`; `role` to the kind's."""
    kid = key_id(key.public_key()) if key is not None else b"\0" * 8
    made = parse_time(created) if created else datetime.datetime.now(datetime.timezone.utc)
    manifest = Manifest(
        kind=kind, version=version, target=target, key_id=kid.hex(), note=note,
        created=iso(made), role=role or KIND_ROLE[kind],  # type: ignore[arg-type]
        expires=expires or iso(made + datetime.timedelta(days=DEFAULT_LIFE_DAYS)),
        files=tuple(PayloadFile(name=n, role=r, size=len(b), sha256=hashlib.sha256(b).hexdigest())
                    for n, r, b in files))
    body = json.dumps(manifest.model_dump(mode="json", exclude_none=True), sort_keys=True,
                      separators=(",", ":")).encode()
    sig_len = SIGNATURE_LEN if key is not None else 0
    signed = HEADER.pack(MAGIC, FORMAT, kid, len(body), sig_len) + body
    signature = key.sign(signed) if key is not None else b""
    return signed + signature + b"".join(b for _, _, b in files)


def _read(source: Path | bytes, name: str, max_bytes: int) -> bytes:
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
    else:
        try:
            size = source.stat().st_size
            if size > max_bytes:
                raise BundleRefused(name, "too_large", f"{size} bytes, at most {max_bytes}")
            with source.open("rb") as f:
                data = f.read(max_bytes + 1)
        except OSError as exc:
            raise BundleRefused(name, "unreadable", str(exc.strerror or exc)) from None
    if len(data) > max_bytes:
        raise BundleRefused(name, "too_large", f"{len(data)} bytes, at most {max_bytes}")
    return data


def _signed_manifest(data: bytes, name: str, trust: TrustStore) -> Manifest:
    """Check the header and signature, then (only then) parse the manifest."""
    if len(data) < HEADER.size or data[:4] != MAGIC:
        raise BundleRefused(name, "malformed", "no FWB1 header")
    magic, fmt, kid, mlen, slen = HEADER.unpack_from(data)
    if fmt != FORMAT:
        raise BundleRefused(name, "malformed", f"bundle format {fmt}, this box reads {FORMAT}")
    if slen == 0:
        raise BundleRefused(name, "unsigned", "the bundle carries no signature")
    if slen != SIGNATURE_LEN or mlen > MAX_MANIFEST or HEADER.size + mlen + slen > len(data):
        raise BundleRefused(name, "tampered", "header lengths do not fit the file")
    end = HEADER.size + mlen
    try:
        roles = trust.check(kid, data[end:end + slen], data[:end])
    except ValueError as exc:
        reason = str(exc)
        detail = {"revoked_key": f"key {kid.hex()} is revoked on this box",
                  "wrong_key": f"key {kid.hex()} is not among the trusted keys",
                  "tampered": f"the signature of key {kid.hex()} does not match"}[reason]
        raise BundleRefused(name, reason, detail) from None  # type: ignore[arg-type]
    try:
        manifest = Manifest.model_validate_json(data[HEADER.size:end])
    except ValidationError as exc:  # signed, but not by our tools: still refused
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "manifest"
        raise BundleRefused(name, "malformed", f"manifest {where}: {first['msg']}") from None
    if manifest.key_id != kid.hex():
        raise BundleRefused(name, "tampered", "the manifest names another key")
    if manifest.role not in roles:
        raise BundleRefused(name, "wrong_role", f"key {kid.hex()} signs {', '.join(sorted(roles))}"
                                                f" bundles, not {manifest.role}")
    return manifest


def verify(source: Path | bytes, trust: TrustStore, *, site: str | None = None,
           fleet: str | None = None, installed: dict[str, str] | None = None,
           max_bytes: int = MAX_BUNDLE, name: str | None = None, device: str | None = None,
           now: datetime.datetime | None = None) -> Verified:
    """Verify a bundle (a path or its bytes); raises BundleRefused with the reason.

    `site`/`fleet`: this box (None skips the target check); `device`: this box's provisioned
    device id (a bundle naming another, or any when the box has none, is refused);
    `installed`: kind -> the version in force, and a bundle not newer than it is refused
    (anti-rollback); `now`: the time the expiry is checked against.
    """
    label = name or (str(source) if isinstance(source, Path) else "bundle")
    data = _read(source, label, max_bytes)
    manifest = _signed_manifest(data, label, trust)
    expires = parse_time(manifest.expires)
    if (now or datetime.datetime.now(datetime.timezone.utc)) > expires:
        raise BundleRefused(label, "expired", f"expired on {iso(expires)}")
    target = manifest.target
    if target.device is not None and target.device != device:
        here = f"device {device}" if device else "a box with no device id"
        raise BundleRefused(label, "other_device", f"made for device {target.device}, this is "
                                                   f"{here}")
    if site is not None or fleet is not None:
        if not ((target.site is not None and target.site == site)
                or (target.fleet is not None and target.fleet == fleet)):
            want = f"site {target.site}" if target.site else f"fleet {target.fleet}"
            here = f"site {site}" + (f", fleet {fleet}" if fleet else "")
            raise BundleRefused(label, "other_site", f"made for {want}, this box is {here}")
    floor = (installed or {}).get(manifest.kind)
    if floor is not None and version_key(manifest.version) <= version_key(floor):
        raise BundleRefused(label, "older", f"{manifest.kind} version {manifest.version} is not "
                                            f"newer than the installed {floor}")
    offset = HEADER.size + HEADER.unpack_from(data)[3] + SIGNATURE_LEN
    payload: dict[str, bytes] = {}
    for f in manifest.files:
        chunk = data[offset:offset + f.size]
        if len(chunk) != f.size:
            raise BundleRefused(label, "tampered", f"{f.name} is cut short (half-written?)")
        if hashlib.sha256(chunk).hexdigest() != f.sha256:
            raise BundleRefused(label, "tampered", f"{f.name} does not match its SHA-256")
        payload[f.name] = chunk
        offset += f.size
    if offset != len(data):
        raise BundleRefused(label, "tampered", f"{len(data) - offset} bytes after the payload")
    return Verified(manifest, payload, hashlib.sha256(data).hexdigest(), len(data), data)
