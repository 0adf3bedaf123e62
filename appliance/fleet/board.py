"""The office's picture of every cell, built from what the broker delivers (with de-duplication
by ``msg_id``: a message resent after a reconnect is counted, not shown twice)."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Any

from appliance.fleet.topics import decode, parse_topic

#: message ids remembered per cell for de-duplication
SEEN_KEPT = 20000


@dataclass
class Cell:
    """What the fleet page knows about one cell."""

    site: str
    cell: str
    online: bool = False
    last_seen: float = 0.0
    status: dict[str, Any] = field(default_factory=dict)
    progress: dict[str, Any] = field(default_factory=dict)
    events: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=20))
    received: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    last_seq: dict[str, int] = field(default_factory=dict)
    seen: OrderedDict[str, None] = field(default_factory=OrderedDict)

    def as_dict(self, stale_after_s: float) -> dict[str, Any]:
        """JSON form for the page."""
        age = time.time() - self.last_seen if self.last_seen else None
        status = self.status
        return {"site": self.site, "cell": self.cell, "online": self.online,
                "stale": bool(self.online and age is not None and age > stale_after_s),
                "last_seen_s": None if age is None else round(age, 1),
                "site_name": status.get("site"), "design": status.get("design"),
                "wall_name": status.get("wall_name"),
                "design_version": status.get("design_version"), "cycle": status.get("cycle"),
                "health": status.get("health"), "led": status.get("led"),
                "attention": status.get("attention") or {}, "done": status.get("done"),
                "installed": self.progress.get("installed"), "total": self.progress.get("total"),
                "events": list(self.events)[::-1], "received": self.received,
                "duplicates": self.duplicates, "out_of_order": self.out_of_order}


class Board:
    """Every cell seen on the broker (thread-safe; fed from the MQTT network thread)."""

    def __init__(self, prefix: str = "framewright", events_kept: int = 20,
                 stale_after_s: float = 120.0) -> None:
        self.prefix, self.events_kept, self.stale_after_s = prefix, events_kept, stale_after_s
        self.cells: dict[tuple[str, str], Cell] = {}
        self.ignored = 0
        self._lock = threading.Lock()

    def _cell(self, site: str, cell: str) -> Cell:
        key = (site, cell)
        if key not in self.cells:
            self.cells[key] = Cell(site, cell, events=deque(maxlen=self.events_kept))
        return self.cells[key]

    def _first_time(self, cell: Cell, doc: dict[str, Any]) -> bool:
        msg_id = doc.get("msg_id")
        if not isinstance(msg_id, str):
            return True  # retained status and last wills carry no id
        if msg_id in cell.seen:
            cell.duplicates += 1
            return False
        cell.seen[msg_id] = None
        if len(cell.seen) > SEEN_KEPT:
            cell.seen.popitem(last=False)
        epoch, seq = msg_id.rsplit("-", 1)[0], doc.get("seq")
        if isinstance(seq, int):
            if seq < cell.last_seq.get(epoch, 0):
                cell.out_of_order += 1
            cell.last_seq[epoch] = max(seq, cell.last_seq.get(epoch, 0))
        return True

    def on_message(self, topic: str, payload: bytes, _retain: bool) -> None:
        """Take one MQTT message into the picture."""
        where = parse_topic(topic, self.prefix)
        doc = decode(payload) if where is not None else None
        if where is None or doc is None:
            self.ignored += 1
            return
        site, cell_id, name = where
        with self._lock:
            cell = self._cell(site, cell_id)
            if not self._first_time(cell, doc):
                return
            cell.received += 1
            cell.last_seen = time.time()
            data = doc.get("data")
            if not isinstance(data, dict):
                return
            if name == "status":
                cell.online = bool(data.get("online"))
                if cell.online:
                    cell.status = data
                    cell.progress = {"installed": len(data.get("installed") or []),
                                     "total": len(data.get("components") or [])}
            elif name == "state":
                cell.online = True
                cell.progress = {"installed": len(data.get("installed") or []),
                                 "total": len(data.get("installed") or [])
                                 + len(data.get("uninstalled") or [])}
            elif name == "events":
                cell.online = True
                cell.events.append({**data, "type": doc.get("kind"), "seq": doc.get("seq")})

    def snapshot(self) -> list[dict[str, Any]]:
        """Every cell, sorted by site and cell."""
        with self._lock:
            return [self.cells[k].as_dict(self.stale_after_s) for k in sorted(self.cells)]
