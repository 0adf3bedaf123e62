"""The store-and-forward queue: what the cell would publish, kept in its SQLite store.

Rows live in the service's own database file (tables ``fleet_outbox`` and ``fleet_cursor``), so
taking a stored event into the queue and moving the cursor past it is one transaction: after a
power cut every event is either queued or still ahead of the cursor. Telemetry (state, plan,
metrics, status) is bounded and its oldest rows go first; events and confirmations are never
dropped. A row leaves the queue only when the broker has acknowledged it (QoS 1 PUBACK).
"""

from __future__ import annotations

import json
import secrets
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from appliance.fleet.errors import FleetError

Kind = Literal["telemetry", "event"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS fleet_outbox (
  seq INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, topic TEXT NOT NULL,
  kind TEXT NOT NULL CHECK (kind IN ('telemetry', 'event')), retain INTEGER NOT NULL,
  payload TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS fleet_cursor (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS fleet_outbox_kind ON fleet_outbox (kind, seq);
"""


@dataclass(frozen=True)
class Message:
    """One queued message: its place in the queue, topic and payload bytes."""

    seq: int
    topic: str
    payload: bytes
    retain: bool
    kind: Kind


class Outbox:
    """A durable, ordered, bounded queue of MQTT messages (thread-safe)."""

    def __init__(self, path: str | Path, telemetry_max: int = 5000) -> None:
        self.path = Path(path)
        self.telemetry_max = telemetry_max
        self.dropped = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False,
                                       isolation_level=None, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            # NORMAL (no fsync per commit) is enough here and spares the eMMC: a power cut can
            # only roll back the last transactions whole, and then the cursor rolls back with
            # the rows it moved past (they are queued again from the service's own fsync'd
            # tables), or an acknowledged message is sent again (the receiver knows its msg_id)
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise FleetError(f"{self.path}: cannot open the fleet queue: {exc}") from None
        self._lock = threading.Lock()
        self.epoch = self.cursor("epoch") or self._new_epoch()

    def _new_epoch(self) -> str:
        epoch = secrets.token_hex(4)
        self.set_cursor("epoch", epoch)
        return epoch

    def msg_id(self, seq: int) -> str:
        """The de-duplication id of a queued message: this queue's epoch and its sequence."""
        return f"{self.epoch}-{seq}"

    # -- cursors (how far the store's events and confirmations have been queued) ----------
    def cursor(self, name: str) -> str | None:
        """A stored cursor value."""
        with self._lock:
            row = self._db.execute("SELECT value FROM fleet_cursor WHERE name = ?",
                                   (name,)).fetchone()
        return None if row is None else str(row[0])

    def set_cursor(self, name: str, value: str) -> None:
        """Store a cursor value durably."""
        with self._lock:
            self._db.execute("INSERT OR REPLACE INTO fleet_cursor (name, value) VALUES (?, ?)",
                             (name, value))

    # -- the queue ------------------------------------------------------------------------
    def put(self, items: list[tuple[str, Kind, bool, Any]],
            cursors: dict[str, str] | None = None) -> list[int]:
        """Queue (topic, kind, retain, document) items, and move cursors, in one transaction.

        Each document gets its ``msg_id`` and ``seq`` (its place in the queue) before it is stored.
        """
        seqs: list[int] = []
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                for topic, kind, retain, doc in items:
                    cur = self._db.execute(
                        "INSERT INTO fleet_outbox (created, topic, kind, retain, payload) "
                        "VALUES (?, ?, ?, ?, '')", (time.time(), topic, kind, int(retain)))
                    seq = int(cur.lastrowid or 0)
                    if isinstance(doc, dict):
                        doc = {**doc, "msg_id": self.msg_id(seq), "seq": seq}
                    self._db.execute("UPDATE fleet_outbox SET payload = ? WHERE seq = ?",
                                     (json.dumps(doc, separators=(",", ":")), seq))
                    seqs.append(seq)
                for name, value in (cursors or {}).items():
                    self._db.execute("INSERT OR REPLACE INTO fleet_cursor (name, value) "
                                     "VALUES (?, ?)", (name, value))
                self._drop_oldest_telemetry()
                self._db.execute("COMMIT")
            except sqlite3.Error as exc:
                self._db.execute("ROLLBACK")
                raise FleetError(f"{self.path}: cannot queue fleet messages: {exc}") from None
        return seqs

    def _drop_oldest_telemetry(self) -> None:
        (count,) = self._db.execute(
            "SELECT COUNT(*) FROM fleet_outbox WHERE kind = 'telemetry'").fetchone()
        excess = int(count) - self.telemetry_max
        if excess > 0:
            self._db.execute(
                "DELETE FROM fleet_outbox WHERE seq IN (SELECT seq FROM fleet_outbox "
                "WHERE kind = 'telemetry' ORDER BY seq LIMIT ?)", (excess,))
            self.dropped += excess

    def peek(self, after: int = 0, limit: int = 100) -> list[Message]:
        """The oldest queued messages with a sequence above ``after``, in order."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, topic, payload, retain, kind FROM fleet_outbox WHERE seq > ? "
                "ORDER BY seq LIMIT ?", (after, limit)).fetchall()
        return [Message(int(s), str(t), str(p).encode("utf-8"), bool(r), k)
                for s, t, p, r, k in rows]

    def ack(self, seq: int) -> None:
        """The broker has the message: it leaves the queue."""
        with self._lock:
            self._db.execute("DELETE FROM fleet_outbox WHERE seq = ?", (seq,))

    def depth(self) -> dict[str, int]:
        """Queued messages by kind."""
        with self._lock:
            rows = self._db.execute(
                "SELECT kind, COUNT(*) FROM fleet_outbox GROUP BY kind").fetchall()
        out = {"telemetry": 0, "event": 0}
        out.update({str(k): int(n) for k, n in rows})
        return out

    def read_table(self, sql: str, args: tuple[Any, ...]) -> list[tuple[Any, ...]]:
        """Rows of the service's own tables (events, confirmations) in the same database."""
        with self._lock:
            try:
                return list(self._db.execute(sql, args).fetchall())
            except sqlite3.OperationalError:
                return []  # the service has not created the table yet

    def close(self) -> None:
        """Close the connection (queued rows stay)."""
        with self._lock:
            self._db.close()
