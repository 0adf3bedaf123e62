"""USB sticks are only a transport for signed bundles: each `.fwb` on a mounted stick is handed
to the update staging; anything else, and every mishap with the stick, is one clear event.

A file is looked at once its size and time stopped changing (one poll apart), so a stick
still being written is waited for; a stick pulled mid-read is retried when it is back; a
file larger than the box accepts is refused from its size alone; a stick with thousands of
files is scanned only up to a limit; and what was seen is remembered across restarts (in the
update ledger), so the same bundle re-inserted is announced, never staged twice.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from appliance.updates.bundle import Verified, version_key
from appliance.updates.errors import BundleRefused
from appliance.updates.staging import Updates

log = logging.getLogger(__name__)
BUNDLE_SUFFIX = ".fwb"
#: files the old USB path took; now refused as unsigned so the crew knows why
LEGACY_SUFFIXES = (".dxf", ".json", ".btlx", ".ifc")
MAX_SCAN = 5000  # directory entries looked at per poll
MAX_DEPTH = 3
MAX_BUNDLES = 10  # bundles handled per poll


@dataclass(frozen=True)
class Seen:
    """A file as the last poll saw it (size and mtime identify a settled copy)."""

    size: int
    mtime_ns: int


class BundleWatcher:
    """Polls the mount folder every `poll_s` and hands settled bundles to `updates`."""

    def __init__(self, folder: Path, poll_s: float, updates: Updates,
                 event: Callable[..., None]) -> None:
        self.folder, self.poll_s, self.updates, self.event = Path(folder), poll_s, updates, event
        self.last: dict[Path, Seen] = {}  # what the previous poll saw
        self.done: dict[Path, Seen] = {}  # handled while present (forgotten when it goes)
        self._next = 0.0
        self._warned_full = False

    def _scan(self) -> dict[Path, Seen]:
        found: dict[Path, Seen] = {}
        looked = 0
        stack = [(self.folder, 0)]
        while stack:
            folder, depth = stack.pop()
            try:
                with os.scandir(folder) as it:
                    for entry in it:
                        looked += 1
                        if looked > MAX_SCAN:
                            if not self._warned_full:
                                self._warned_full = True
                                self.event("usb", "attention", f"the stick has more than "
                                           f"{MAX_SCAN} files; only the first were looked at")
                            return found
                        if entry.name.startswith("."):
                            continue
                        if entry.is_dir(follow_symlinks=False) and depth < MAX_DEPTH:
                            stack.append((Path(entry.path), depth + 1))
                        elif entry.is_file(follow_symlinks=False) and \
                                entry.name.lower().endswith((BUNDLE_SUFFIX, *LEGACY_SUFFIXES)):
                            st = entry.stat(follow_symlinks=False)
                            found[Path(entry.path)] = Seen(st.st_size, st.st_mtime_ns)
            except OSError as exc:  # pulled while we looked
                log.info("cannot list %s: %s", folder, exc)
        return found

    def poll(self, force: bool = False) -> list[int]:
        """Look at the stick; returns the ledger ids of entries staged by this call."""
        now = time.monotonic()
        if not force and now < self._next:
            return []
        self._next = now + self.poll_s
        if not self.folder.is_dir():
            self.last, self.done, self._warned_full = {}, {}, False
            return []
        present = self._scan()
        settled = [p for p, s in sorted(present.items())
                   if self.last.get(p) == s and self.done.get(p) != s]
        self.last = present
        self.done = {p: s for p, s in self.done.items() if p in present}
        legacy = [p for p in settled if p.suffix.lower() != BUNDLE_SUFFIX]
        if legacy:
            names = ", ".join(p.name for p in legacy[:3]) + (" ..." if len(legacy) > 3 else "")
            self.updates.refuse(BundleRefused(
                f"{len(legacy)} files ({names})", "unsigned", "designs come only in signed "
                "bundles (.fwb) made with `framewright bundle create`"), "usb")
            self.done.update((p, present[p]) for p in legacy)
        settled = [p for p in settled if p.suffix.lower() == BUNDLE_SUFFIX]
        if len(settled) > MAX_BUNDLES:
            self.event("usb", "attention", f"{len(settled)} bundles on the stick; the first "
                       f"{MAX_BUNDLES} are looked at now, the rest on the next polls")
            settled = settled[:MAX_BUNDLES]
        verified: list[tuple[Path, Verified]] = []
        for path in settled:
            result = self._look(path, present[path])
            if result is not None:
                verified.append((path, result))
        staged: list[int] = []
        for path, v in sorted(verified, key=lambda pv: version_key(pv[1].manifest.version)):
            try:
                out = self.updates.stage(v, f"usb:{path.name}", path.name)
            except BundleRefused as exc:
                self.updates.refuse(exc, f"usb:{path.name}")
                self._remember(path, present[path], v.sha256, f"refused: {exc.reason}")
                continue
            self._remember(path, present[path], v.sha256, f"entry {out.entry.id}")
            if not out.again:
                staged.append(out.entry.id)
        return staged

    def _remember(self, path: Path, seen: Seen, key: str, outcome: str) -> None:
        self.done[path] = seen
        self.updates.ledger.remember(key, outcome)

    def _look(self, path: Path, seen: Seen) -> Verified | None:
        """Read and verify one settled file; every problem is one event."""
        origin = f"usb:{path.name}"
        limit = self.updates.settings.max_bundle_mb * 1024 * 1024
        if seen.size > limit:
            self._refuse(path, seen, f"{path.name}:{seen.size}:{seen.mtime_ns}", BundleRefused(
                path.name, "too_large", f"{seen.size} bytes, at most {limit}"))
            return None
        try:
            with path.open("rb") as f:
                data = f.read(limit + 1)
        except OSError as exc:  # pulled mid-read: try again when it is back
            self.event("usb", "attention", f"{path.name}: could not be read from the stick "
                       f"({exc.strerror or exc}); was it pulled?", {"file": path.name})
            return None
        key = hashlib.sha256(data).hexdigest()
        before = self.updates.ledger.seen(key)
        if before is not None:
            self.done[path] = seen
            self.event("usb", "info", f"{path.name}: seen before ({before}); nothing to do",
                       {"file": path.name})
            return None
        try:
            return self.updates.verify(data, path.name)
        except BundleRefused as exc:
            self._refuse(path, seen, key, exc, origin)
            return None

    def _refuse(self, path: Path, seen: Seen, key: str, exc: BundleRefused,
                origin: str | None = None) -> None:
        if self.updates.ledger.seen(key) is None:
            self.updates.refuse(exc, origin or f"usb:{path.name}")
        else:
            self.event("usb", "info", f"{path.name}: refused before; nothing to do")
        self._remember(path, seen, key, f"refused: {exc.reason}")
