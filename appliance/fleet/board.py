"""The office's picture of every cell, built from what the broker delivers.

De-duplication by ``msg_id`` and the picture itself live in SQLite (:mod:`history`), so a
message resent after a reconnect or a page restart is counted, not shown twice, and nothing
grows with the traffic in memory. Freshness comes from the message's own time (an old backlog
looks old); online/offline from the link's birth and death with their sequence number (a late
will of an earlier connection does not turn a cell that is back offline). A message whose
fields do not have the expected types is counted as malformed and dropped."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from appliance.fleet.history import History
from appliance.fleet.topics import decode, parse_topic

#: what a cell's document keeps across restarts (the events are kept in their own table)
_KEPT = ("online", "last_seen", "status", "progress", "received", "duplicates", "out_of_order",
         "malformed", "last_seq", "link_seq", "link_epoch")


class MalformedError(ValueError):
    """A fleet message with a field of the wrong type."""


def _count(data: dict[str, Any], key: str) -> int:
    value = data.get(key) or []
    if not isinstance(value, list):
        raise MalformedError(f"'{key}' is {type(value).__name__}, not a list")
    return len(value)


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
    malformed: int = 0
    last_seq: dict[str, int] = field(default_factory=dict)
    link_seq: int = 0
    link_epoch: str = ""

    def doc(self) -> dict[str, Any]:
        """What is stored (everything but the events)."""
        return {k: getattr(self, k) for k in _KEPT}

    def as_dict(self, stale_after_s: float, now: float, events: int = 20) -> dict[str, Any]:
        """JSON form for the page (the newest ``events`` events first)."""
        age = max(0.0, now - self.last_seen) if self.last_seen else None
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
                "events": [self.events[-1 - i] for i in range(min(events, len(self.events)))],
                "received": self.received,
                "duplicates": self.duplicates, "out_of_order": self.out_of_order,
                "malformed": self.malformed, "link_seq": self.link_seq}


class Board:
    """Every cell seen on the broker (thread-safe; fed from the MQTT network thread)."""

    def __init__(self, prefix: str = "framewright", events_kept: int = 20,
                 stale_after_s: float = 120.0, history: Path | str = ":memory:",
                 history_kept: int = 2000, autocommit: bool = True) -> None:
        self.prefix, self.events_kept, self.stale_after_s = prefix, events_kept, stale_after_s
        self.history = History(history, history_kept, autocommit)
        self.cells: dict[tuple[str, str], Cell] = {}
        self.ignored = 0
        self.malformed = 0
        self.duplicates = 0
        self.events_taken = self.history.event_count()
        self._lock = threading.Lock()
        for site, cell_id, doc, events in self.history.cells():
            cell = self._cell(site, cell_id)
            for key in _KEPT:
                if key in doc:
                    setattr(cell, key, doc[key])
            cell.events.extend(events[-self.events_kept:])

    def _cell(self, site: str, cell: str) -> Cell:
        key = (site, cell)
        if key not in self.cells:
            self.cells[key] = Cell(site, cell, events=deque(maxlen=self.events_kept))
        return self.cells[key]

    def on_message(self, topic: str, payload: bytes, _retain: bool) -> None:
        """Take one MQTT message into the picture (a malformed one is counted and dropped)."""
        where = parse_topic(topic, self.prefix)
        doc = decode(payload) if where is not None else None
        if where is None or doc is None:
            self.ignored += 1
            return
        site, cell_id, name = where
        with self._lock:
            cell = self._cell(site, cell_id)
            try:
                self._take(cell, name, doc)
            except MalformedError:
                cell.malformed += 1
                self.malformed += 1
                raise

    def _take(self, cell: Cell, name: str, doc: dict[str, Any]) -> None:
        """Apply one message to a copy first; only a message that fits changes the cell."""
        data = doc.get("data")
        msg_id = doc.get("msg_id")
        if not isinstance(data, dict) or (msg_id is not None and not isinstance(msg_id, str)):
            raise MalformedError("no data object or a msg_id that is not a string")
        new = Cell(cell.site, cell.cell, **{k: getattr(cell, k) for k in _KEPT})
        new.last_seq = dict(cell.last_seq)
        event = self._apply(new, name, doc, data)
        new.received += 1
        created = doc.get("created")
        if isinstance(created, (int, float)) and not isinstance(created, bool):
            new.last_seen = max(new.last_seen, min(float(created), time.time()))
        seq = doc.get("seq")
        if isinstance(msg_id, str) and isinstance(seq, int):
            epoch = msg_id.rsplit("-", 1)[0]
            if seq < new.last_seq.get(epoch, 0):
                new.out_of_order += 1
            new.last_seq[epoch] = max(seq, new.last_seq.get(epoch, 0))
        if not self.history.take(cell.site, cell.cell, msg_id, new.doc(), event):
            cell.duplicates += 1
            self.duplicates += 1
            return
        for key in _KEPT:
            setattr(cell, key, getattr(new, key))
        if event is not None:
            cell.events.append(event)
            self.events_taken += 1

    def _apply(self, cell: Cell, name: str, doc: dict[str, Any],
               data: dict[str, Any]) -> dict[str, Any] | None:
        """The message's effect on ``cell``; returns the event to keep, if any."""
        if name == "link":
            seq, epoch = data.get("link_seq"), data.get("epoch")
            if not isinstance(seq, int) or not isinstance(epoch, str):
                raise MalformedError("a link message without link_seq and epoch")
            if epoch != cell.link_epoch or seq >= cell.link_seq:  # else a late will: ignored
                cell.link_seq, cell.link_epoch = seq, epoch
                cell.online = bool(data.get("online"))
        elif name == "status":
            if data.get("online") is not False:
                cell.status = data
                cell.progress = {"installed": _count(data, "installed"),
                                 "total": _count(data, "components")}
        elif name == "state":
            installed = _count(data, "installed")
            cell.progress = {"installed": installed,
                             "total": installed + _count(data, "uninstalled")}
        elif name == "events":
            return {**data, "type": doc.get("kind"), "seq": doc.get("seq")}
        return None

    def commit(self) -> None:
        """Make what was taken durable (the link acknowledges the messages after this)."""
        self.history.commit()

    def page(self, offset: int = 0, limit: int = 100, site: str | None = None,
             events: int = 20) -> tuple[int, list[dict[str, Any]]]:
        """(how many cells, one page of them sorted by site and cell, ``events`` each)."""
        now = time.time()
        with self._lock:
            keys = sorted(k for k in self.cells if site is None or k[0] == site)
            return len(keys), [self.cells[k].as_dict(self.stale_after_s, now, events)
                               for k in keys[offset:offset + limit]]

    def snapshot(self) -> list[dict[str, Any]]:
        """Every cell, sorted by site and cell."""
        return self.page(0, len(self.cells) or 1, events=self.events_kept)[1]
