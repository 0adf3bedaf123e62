"""The fleet page's memory in SQLite: each cell's picture, its last events and the message ids
already taken (de-duplication), kept across restarts and bounded per cell.

A savepoint per message holds its id and its effect together; messages are committed in
groups (:meth:`History.commit`, called by the link before it sends their MQTT acknowledgements,
paho's manual ack): a page killed before a commit gets those messages again from its broker
session, and recognises any it had already taken."""

from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

from appliance.fleet.errors import FleetError
from appliance.fleet.outbox import open_db

_SCHEMA = """
CREATE TABLE IF NOT EXISTS fleet_seen (site TEXT NOT NULL, cell TEXT NOT NULL,
  msg_id TEXT NOT NULL, n INTEGER NOT NULL, PRIMARY KEY (site, cell, msg_id)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS fleet_seen_n ON fleet_seen (site, cell, n);
CREATE TABLE IF NOT EXISTS fleet_cells (site TEXT NOT NULL, cell TEXT NOT NULL,
  doc TEXT NOT NULL, PRIMARY KEY (site, cell));
CREATE TABLE IF NOT EXISTS fleet_events (id INTEGER PRIMARY KEY AUTOINCREMENT,
  site TEXT NOT NULL, cell TEXT NOT NULL, msg_id TEXT, doc TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS fleet_events_cell ON fleet_events (site, cell, id);
"""


class History:
    """Cells, events and seen message ids of the fleet page (thread-safe)."""

    def __init__(self, path: str | Path, kept: int = 2000, autocommit: bool = True) -> None:
        self.path, self.kept, self.autocommit = Path(path), kept, autocommit
        try:
            self._db = open_db(self.path, _SCHEMA)
            self._n = {(str(s), str(c)): int(n) for s, c, n in self._db.execute(
                "SELECT site, cell, MAX(n) FROM fleet_seen GROUP BY site, cell")}
        except (OSError, sqlite3.Error) as exc:
            raise FleetError(f"{self.path}: cannot open the fleet history: {exc}") from None
        self._lock = threading.Lock()

    def cells(self) -> list[tuple[str, str, dict[str, Any], list[dict[str, Any]]]]:
        """Every stored cell with its document and its last ``limit`` events, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT site, cell, doc FROM fleet_cells").fetchall()
            out = []
            for site, cell, doc in rows:
                events = [json.loads(d) for (d,) in self._db.execute(
                    "SELECT doc FROM fleet_events WHERE site = ? AND cell = ? ORDER BY id DESC "
                    "LIMIT 1000", (site, cell))][::-1]
                out.append((str(site), str(cell), json.loads(doc), events))
        return out

    def take(self, site: str, cell: str, msg_id: str | None, doc: dict[str, Any],
             event: dict[str, Any] | None) -> bool:
        """Record one message: False (nothing changed) when ``msg_id`` was taken before;
        else the cell's new document and the event (if any), in one transaction."""
        key = (site, cell)
        with self._lock:
            try:
                if not self._db.in_transaction:
                    self._db.execute("BEGIN IMMEDIATE")
                self._db.execute("SAVEPOINT message")
                if msg_id is not None:
                    n = self._n.get(key, 0) + 1
                    cur = self._db.execute("INSERT OR IGNORE INTO fleet_seen VALUES (?, ?, ?, ?)",
                                           (site, cell, msg_id, n))
                    if cur.rowcount == 0:
                        self._db.execute("RELEASE message")
                        if self.autocommit:
                            self._db.execute("COMMIT")
                        return False
                    self._n[key] = n
                    if n % max(1, self.kept // 4) == 0:
                        self._prune(site, cell, n)
                self._db.execute("INSERT OR REPLACE INTO fleet_cells VALUES (?, ?, ?)",
                                 (site, cell, json.dumps(doc, separators=(",", ":"))))
                if event is not None:
                    self._db.execute("INSERT INTO fleet_events (site, cell, msg_id, doc) "
                                     "VALUES (?, ?, ?, ?)", (site, cell, msg_id,
                                                             json.dumps(event, separators=(",", ":"))))
                self._db.execute("RELEASE message")
                if self.autocommit:
                    self._db.execute("COMMIT")
            except sqlite3.Error as exc:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK TO message")
                    self._db.execute("RELEASE message")
                raise FleetError(f"{self.path}: cannot record a fleet message: {exc}") from None
        return True

    def commit(self) -> None:
        """Make the messages taken so far durable (before they are acknowledged)."""
        with self._lock:
            try:
                if self._db.in_transaction:
                    self._db.execute("COMMIT")
            except sqlite3.Error as exc:
                raise FleetError(f"{self.path}: cannot commit fleet messages: {exc}") from None

    def _prune(self, site: str, cell: str, n: int) -> None:
        self._db.execute("DELETE FROM fleet_seen WHERE site = ? AND cell = ? AND n <= ?",
                         (site, cell, n - self.kept))
        self._db.execute(
            "DELETE FROM fleet_events WHERE site = ? AND cell = ? AND id <= (SELECT id FROM "
            "fleet_events WHERE site = ? AND cell = ? ORDER BY id DESC LIMIT 1 OFFSET ?)",
            (site, cell, site, cell, self.kept))

    def events(self, site: str, cell: str, after: int = 0,
               limit: int = 1000) -> list[dict[str, Any]]:
        """A cell's kept events after history id ``after``, oldest first (with their ids)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT id, msg_id, doc FROM fleet_events WHERE site = ? AND cell = ? AND id > ? "
                "ORDER BY id LIMIT ?", (site, cell, after, limit)).fetchall()
        return [{**json.loads(d), "history_id": int(i), "msg_id": m} for i, m, d in rows]

    def event_count(self) -> int:
        """Events kept (all cells)."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM fleet_events").fetchone()[0])

    def seen_count(self) -> int:
        """Message ids kept (all cells)."""
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM fleet_seen").fetchone()[0])

    def close(self) -> None:
        """Commit and close the file."""
        self.commit()
        with self._lock:
            self._db.close()
