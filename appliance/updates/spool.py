"""The service's requests for a software change, and the root helper that carries them out.

The service (User=framewright) may not write code that root runs, so it never touches
``releases/``, ``current`` or ``slots.json``. It drops requests into its spool
(``$STATE_DIRECTORY/spool``): a verified bundle (``install-<sha>.fwb``: software, or a key
list that root keeps in its own ``<prefix>/keysets``, so that a revocation cannot be undone
by the service deleting its copy) or a JSON request (``request-<ns>.json``: switch, good,
rollback). ``framewright-updater.path`` starts
``framewright-updater.service`` (root, hardened) when the spool is not empty, and
``framewright-updater.timer`` every minute (a release on trial past its deadline is rolled
back then, whatever the service does); it runs
`framewright update apply`, which re-verifies every bundle against root's keys and this box's
site, fleet and device before a byte is unpacked, and refuses a switch below the floor unless
the request names the version. The spool is the service's, so every file is opened relative
to the spool folder's descriptor with O_NOFOLLOW and read once: a link planted there cannot
make root read or delete anything else. Outcomes go to ``<prefix>/updater.json`` (root's).
"""

from __future__ import annotations

import json
import logging
import os
import stat
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.updates.bundle import MAX_BUNDLE, VERSION_RE, Verified, verify, version_key
from appliance.updates.errors import BundleRefused, SlotError
from appliance.updates.keys import TrustStore
from appliance.updates.slots import Slots, fsync_dir

log = logging.getLogger(__name__)

RESULTS_FILE = "updater.json"
MAX_REQUEST = 16 * 1024
KEEP_RESULTS = 20


class Request(BaseModel):
    """One JSON request from the service."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    action: Literal["switch", "good", "rollback"]
    version: str = Field(..., pattern=VERSION_RE)
    who: str = Field("service", max_length=120)
    expect_up: list[str] = Field(default_factory=list, max_length=64)
    downgrade: str | None = Field(None, pattern=VERSION_RE,
                                  description="names the version: a switch below the floor")
    reason: str = Field("", max_length=300)


class Spool:
    """The service's side: write requests atomically (a dot-file renamed into place)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def _put(self, name: str, data: bytes) -> Path:
        self.folder.mkdir(mode=0o770, parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".part-")
        os.fchmod(fd, 0o640)  # root's updater reads it as a member of the group
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        final = self.folder / name
        os.replace(tmp, final)
        fsync_dir(self.folder)
        return final

    def install(self, bundle: bytes, sha256: str) -> Path:
        """Ask root to unpack a verified software bundle into its slot (or keep a key list)."""
        return self._put(f"install-{sha256[:16]}.fwb", bundle)

    def request(self, action: str, version: str, **fields: Any) -> Path:
        """Ask root to switch to a release, mark it good or roll it back."""
        req = Request(action=action, version=version, **fields)  # type: ignore[arg-type]
        return self._put(f"request-{time.time_ns()}.json", req.model_dump_json().encode())


@dataclass
class Box:
    """What the root helper checks a bundle against: root's keys, this box's names."""

    trust: Callable[[], TrustStore]
    site: str | None
    fleet: str | None
    device: str | None


def _read_entries(folder: Path) -> list[tuple[str, bytes]]:
    """Every regular file in the spool (dot-files are being written), read once and removed."""
    try:
        dfd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise SlotError(f"{folder}: not a spool folder: {exc.strerror}") from None
    out = []
    try:
        for name in sorted(os.listdir(dfd)):
            if name.startswith("."):
                continue
            try:
                fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dfd)
            except OSError as exc:  # a link or a vanished file: dropped, never followed
                log.warning("spool %s/%s skipped: %s", folder, name, exc.strerror)
                _unlink(dfd, name)
                continue
            with os.fdopen(fd, "rb") as f:
                info = os.fstat(f.fileno())
                limit = MAX_BUNDLE if name.endswith(".fwb") else MAX_REQUEST
                data = f.read(limit + 1) if stat.S_ISREG(info.st_mode) else b""
            _unlink(dfd, name)
            if not stat.S_ISREG(info.st_mode) or len(data) > limit:
                log.warning("spool %s/%s skipped: not a regular file or too large", folder, name)
                continue
            out.append((name, data))
    finally:
        os.close(dfd)
    return out


def _unlink(dfd: int, name: str) -> None:
    try:
        os.unlink(name, dir_fd=dfd)
    except OSError:
        pass


def apply(folder: Path, slots: Slots, box: Box,
          restart: Callable[[str], None] = lambda version: None) -> list[str]:
    """Carry out every request in the spool (root); returns one line per request."""
    lines = []
    for name, data in _read_entries(folder):
        try:
            line = _one(name, data, slots, box, restart)
        except (BundleRefused, SlotError) as exc:
            line = f"{name}: refused: {exc.one_line() if isinstance(exc, BundleRefused) else exc}"
        log.info("updater: %s", line)
        lines.append(line)
        record(slots, line)
    overdue = overdue_rollback(slots, restart)
    if overdue is not None:
        log.warning("updater: %s", overdue)
        lines.append(overdue)
        record(slots, overdue)
    return lines


def overdue_rollback(slots: Slots, restart: Callable[[str], None]) -> str | None:
    """A release on trial past its deadline goes back, whether or not the service asked
    (framewright-updater.timer runs this every minute: a silent candidate cannot stay)."""
    state = slots.state()
    if not slots.overdue():
        return None
    target = slots.rollback("not healthy before its deadline (root's updater)")
    if target is not None:
        restart(target)
    return f"release {state.trying} past its deadline: rolled back to {target}"


def _one(name: str, data: bytes, slots: Slots, box: Box,
         restart: Callable[[str], None]) -> str:
    if name.endswith(".fwb"):
        trust = box.trust()
        verified = verify(data, trust, site=box.site, fleet=box.fleet, device=box.device,
                          name=name)
        if verified.manifest.kind == "keys":
            return _keep_keys(name, verified, trust, slots)
        if verified.manifest.kind != "package":
            raise BundleRefused(name, "malformed", f"a {verified.manifest.kind} bundle is not "
                                                   "software")
        floor = slots.below_floor(verified.manifest.version)
        if floor is not None:
            raise BundleRefused(name, "floor", f"software {verified.manifest.version} is older "
                                               f"than the floor {floor}")
        return f"{name}: installed release {slots.install(verified, name)}"
    try:
        req = Request.model_validate_json(data)
    except ValidationError as exc:
        raise SlotError(f"{name}: not a request: {exc.errors()[0]['msg']}") from None
    if req.action == "switch":
        if req.downgrade is not None and req.downgrade != req.version:
            raise SlotError(f"{name}: a downgrade names the version it goes to")
        slots.switch(req.version, req.expect_up,
                     downgrade_by=req.who if req.downgrade else None)
        restart(req.version)
        note = f" (downgrade below the floor, asked for by {req.who})" if req.downgrade else ""
        return f"{name}: release {req.version} on trial, asked for by {req.who}{note}"
    if req.action == "good":
        if not slots.mark_good(req.version):
            raise SlotError(f"{name}: release {req.version} is not on trial and current")
        return f"{name}: release {req.version} marked good; floor {slots.floor()}"
    state = slots.state()
    if state.trying != req.version:
        raise SlotError(f"{name}: release {req.version} is not on trial")
    target = slots.rollback(req.reason or "asked for by the service")
    if target is not None:
        restart(target)
    return f"{name}: release {req.version} rolled back to {target}: {req.reason}"


def _keep_keys(name: str, verified: Verified, trust: TrustStore, slots: Slots) -> str:
    """A key list (signed by a root key root trusts) kept in root's <prefix>/keysets."""
    from appliance.updates import keysets

    m = verified.manifest
    if trust.keys_version is not None and version_key(m.version) <= \
            version_key(trust.keys_version):
        raise BundleRefused(name, "older", f"key list version {m.version} is not newer than "
                                           f"the one in force ({trust.keys_version})")
    found = keysets.read_key_list(verified, name)
    keysets.keep(root_keysets(slots), verified, verified.raw)
    return f"{name}: key list version {m.version} in force for root: {keysets.describe(found)}"


def root_keysets(slots: Slots) -> Path:
    """Where root keeps the key lists it accepted (its updater trusts only these)."""
    return slots.prefix / "keysets"


def record(slots: Slots, line: str) -> None:
    """Append an outcome to <prefix>/updater.json (the last KEEP_RESULTS), read by the service."""
    path = slots.prefix / RESULTS_FILE
    try:
        past = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        past = []
    past = (past if isinstance(past, list) else [])[-(KEEP_RESULTS - 1):]
    past.append({"at": time.time(), "line": line})
    fd, tmp = tempfile.mkstemp(dir=slots.prefix, prefix=".updater-")
    os.fchmod(fd, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(past, f)
    os.replace(tmp, path)


def results(slots: Slots) -> list[dict[str, Any]]:
    """The helper's last outcomes (the service shows them; empty when none)."""
    try:
        past = json.loads((slots.prefix / RESULTS_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    return past if isinstance(past, list) else []
