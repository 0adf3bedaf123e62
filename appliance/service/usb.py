"""USB design updates: a DXF (or components.json) on a mounted stick becomes a new design version
only if it imports cleanly; a bad file is rejected with a fault event and nothing is lost."""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from appliance.design.model import Design
from appliance.errors import BadInputError
from appliance.state.store import Store

log = logging.getLogger(__name__)
SUFFIXES = (".dxf", ".json")


class DesignWatcher:
    """Looks at the mount folder every `poll_s`; each new or changed file is tried once."""

    def __init__(self, folder: Path, poll_s: float, store: Store,
                 read: Callable[[Path], Design], switch: Callable[[Design, int], None],
                 event: Callable[..., None]) -> None:
        self.folder, self.poll_s, self.store = Path(folder), poll_s, store
        self.read, self.switch, self.event = read, switch, event
        self.seen: dict[Path, str] = {}
        self._next = 0.0

    def _candidates(self) -> list[Path]:
        if not self.folder.is_dir():
            return []
        return sorted(p for p in self.folder.rglob("*")
                      if p.is_file() and p.suffix.lower() in SUFFIXES
                      and not p.name.startswith("."))

    def poll(self, force: bool = False) -> list[int]:
        """Import new files; returns the design versions stored by this call."""
        now = time.monotonic()
        if not force and now < self._next:
            return []
        self._next = now + self.poll_s
        stored: list[int] = []
        for path in self._candidates():
            try:
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
            except OSError as exc:  # the stick was pulled while we looked
                log.warning("cannot read %s: %s", path, exc)
                continue
            if self.seen.get(path) == digest:
                continue
            self.seen[path] = digest
            version = self._try(path)
            if version is not None:
                stored.append(version)
        return stored

    def _try(self, path: Path) -> int | None:
        try:
            design = self.read(path)
        except BadInputError as exc:
            self.event("fault", "attention", f"design on USB rejected: {exc.one_line()}",
                       {"file": str(path)})
            return None
        data: dict[str, Any] = design.model_dump(mode="json")
        before = self.store.design()
        version = self.store.add_design(data, f"usb:{path.name}")
        if before is not None and before[0] == version:
            self.event("design", "info", f"{path.name}: same design as version {version}",
                       {"file": str(path)})
            return None
        self.switch(design, version)
        return version
