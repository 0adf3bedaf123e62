"""The store-and-forward queue: what the cell would publish, kept in its SQLite store.

Rows live in the service's own database file (tables ``fleet_outbox`` and ``fleet_cursor``), so
taking a stored event into the queue and moving the cursor past it is one transaction: after a
power cut every event is either queued or still ahead of the cursor. Telemetry (state, plan,
metrics, status) is coalesced: only the newest queued document of each topic waits. Events and
confirmations are never dropped silently: the queue has a disk budget (bytes and age); above
``warn_at`` of it :meth:`Outbox.pressure` says so (the cell raises an attention), and at the
budget the oldest events are compacted into one ``compacted`` event that names how many, which
ids and which times were not forwarded (they stay in the box's own store). A row leaves the
queue only when the broker has acknowledged it (QoS 1 PUBACK).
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
  payload TEXT NOT NULL, size INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS fleet_cursor (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS fleet_outbox_kind ON fleet_outbox (kind, seq);
CREATE INDEX IF NOT EXISTS fleet_outbox_topic ON fleet_outbox (topic, seq);
"""
#: non-retained telemetry older than this is dropped by the broker undelivered (MQTT 5 expiry)
TELEMETRY_EXPIRY_S = 3600


def open_db(path: Path, schema: str) -> sqlite3.Connection:
    """A WAL database shared by threads, with ``schema`` applied (raises OSError/sqlite3.Error).

    NORMAL (no fsync per commit) is enough and spares the eMMC: a power cut can only roll back
    the last transactions whole, and then a cursor rolls back with the rows it moved past, or
    an acknowledged message is sent (or taken) again, which its ``msg_id`` gives away."""
    path.parent.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None, timeout=10.0)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    db.executescript(schema)
    return db


@dataclass(frozen=True)
class Message:
    """One queued message: its place in the queue, topic and payload bytes."""

    seq: int
    topic: str
    payload: bytes
    retain: bool
    kind: Kind

    @property
    def expiry_s(self) -> int | None:
        """The MQTT 5 message expiry: telemetry goes stale, events and retained status never."""
        return TELEMETRY_EXPIRY_S if self.kind == "telemetry" and not self.retain else None


class Outbox:
    """A durable, ordered, bounded queue of MQTT messages (thread-safe)."""

    def __init__(self, path: str | Path, telemetry_max: int = 5000,
                 budget_bytes: int = 256 * 1024 * 1024, max_age_s: float = 30 * 86400,
                 warn_at: float = 0.8) -> None:
        self.path = Path(path)
        self.telemetry_max = telemetry_max
        self.budget_bytes, self.max_age_s, self.warn_at = budget_bytes, max_age_s, warn_at
        self.dropped = 0
        self.coalesced = 0
        self.compacted = 0
        self.rewind_to: int | None = None
        try:
            self._db = open_db(self.path, _SCHEMA)
            columns = {r[1] for r in self._db.execute("PRAGMA table_info(fleet_outbox)")}
            if "size" not in columns:  # a queue from before the disk budget
                self._db.execute("ALTER TABLE fleet_outbox ADD COLUMN size INTEGER NOT NULL "
                                 "DEFAULT 0")
                self._db.execute("UPDATE fleet_outbox SET size = length(CAST(payload AS BLOB))")
            (total,) = self._db.execute(
                "SELECT COALESCE(SUM(size), 0) FROM fleet_outbox").fetchone()
            self.bytes = int(total)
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
                    if kind == "telemetry":
                        self._coalesce(topic)
                    seqs.append(self._insert(topic, kind, retain, doc))
                for name, value in (cursors or {}).items():
                    self._db.execute("INSERT OR REPLACE INTO fleet_cursor (name, value) "
                                     "VALUES (?, ?)", (name, value))
                self._drop_oldest_telemetry()
                self._keep_budget()
                self._db.execute("COMMIT")
            except sqlite3.Error as exc:
                self._db.execute("ROLLBACK")
                self.bytes = self._total()
                raise FleetError(f"{self.path}: cannot queue fleet messages: {exc}") from None
        return seqs

    def _insert(self, topic: str, kind: Kind, retain: bool, doc: Any) -> int:
        cur = self._db.execute(
            "INSERT INTO fleet_outbox (created, topic, kind, retain, payload) "
            "VALUES (?, ?, ?, ?, '')", (time.time(), topic, kind, int(retain)))
        seq = int(cur.lastrowid or 0)
        if isinstance(doc, dict):
            doc = {**doc, "msg_id": self.msg_id(seq), "seq": seq}
        text = json.dumps(doc, separators=(",", ":"))
        size = len(text.encode("utf-8"))
        self._db.execute("UPDATE fleet_outbox SET payload = ?, size = ? WHERE seq = ?",
                         (text, size, seq))
        self.bytes += size
        return seq

    def _delete(self, where: str, args: tuple[Any, ...]) -> list[tuple[Any, ...]]:
        rows = self._db.execute(f"DELETE FROM fleet_outbox WHERE {where} "
                                "RETURNING seq, created, size, payload, topic", args).fetchall()
        self.bytes -= sum(int(r[2]) for r in rows)
        return rows

    def _total(self) -> int:
        (total,) = self._db.execute("SELECT COALESCE(SUM(size), 0) FROM fleet_outbox").fetchone()
        return int(total)

    def _coalesce(self, topic: str) -> None:
        """Only the newest telemetry of a topic waits: an older one queued is replaced."""
        self.coalesced += len(self._delete("topic = ? AND kind = 'telemetry'", (topic,)))

    def _drop_oldest_telemetry(self) -> None:
        (count,) = self._db.execute(
            "SELECT COUNT(*) FROM fleet_outbox WHERE kind = 'telemetry'").fetchone()
        excess = int(count) - self.telemetry_max
        if excess > 0:
            self.dropped += len(self._delete(
                "seq IN (SELECT seq FROM fleet_outbox WHERE kind = 'telemetry' ORDER BY seq "
                "LIMIT ?)", (excess,)))

    def _keep_budget(self) -> None:
        """Past the age or byte budget: telemetry goes, then the oldest events are compacted."""
        too_old = time.time() - self.max_age_s
        self.dropped += len(self._delete("kind = 'telemetry' AND created < ?", (too_old,)))
        old = self._delete("seq IN (SELECT seq FROM fleet_outbox WHERE kind = 'event' "
                           "ORDER BY seq LIMIT 1000) AND created < ?", (too_old,))
        if self.bytes > self.budget_bytes:
            self.dropped += len(self._delete("kind = 'telemetry'", ()))
            while self.bytes > self.budget_bytes * 0.9:
                batch = self._delete("seq IN (SELECT seq FROM fleet_outbox WHERE kind = "
                                     "'event' ORDER BY seq LIMIT 20)", ())
                if not batch:
                    break
                old += batch
        if old:
            row = self._db.execute("SELECT value FROM fleet_cursor WHERE name = 'compacted'"
                                   ).fetchone()
            if row is not None:  # the earlier summary folds into the new one
                old += self._delete("seq = ?", (int(row[0]),))
            self._insert_compacted(old)

    def _insert_compacted(self, rows: list[tuple[Any, ...]]) -> None:
        """One event saying which events were not forwarded (they stay in the box's store),
        in the place of the newest of them, so it goes out before the events kept."""
        count, fresh, ids, first_doc = 0, 0, [], None
        for _seq, _created, _size, payload, _topic in sorted(rows):
            doc = json.loads(payload)
            data = doc.get("data") or {}
            if doc.get("kind") == "compacted":
                count += int(data.get("count", 0))
                ids += [data.get("first_id"), data.get("last_id")]
            else:
                count, fresh = count + 1, fresh + 1
                ids.append(data.get("id"))
            first_doc = first_doc or doc
        known = [i for i in ids if isinstance(i, int)]
        created = [float(r[1]) for r in rows]
        data = {"count": count, "first_id": min(known, default=None),
                "last_id": max(known, default=None), "from": min(created), "to": max(created),
                "message": f"{count} events not forwarded (the fleet queue was over its "
                           "budget); they are kept in the box's own store",
                "severity": "attention"}
        seq = max(int(r[0]) for r in rows)
        doc = {**(first_doc or {}), "kind": "compacted", "data": data, "seq": seq,
               "msg_id": f"{self.epoch}-compacted-{data['first_id']}-{count}"}
        text = json.dumps(doc, separators=(",", ":"))
        size = len(text.encode("utf-8"))
        self._db.execute("INSERT INTO fleet_outbox (seq, created, topic, kind, retain, payload, "
                         "size) VALUES (?, ?, ?, 'event', 0, ?, ?)",
                         (seq, time.time(), str(rows[0][4]), text, size))
        self._db.execute("INSERT OR REPLACE INTO fleet_cursor (name, value) VALUES "
                         "('compacted', ?)", (str(seq),))
        self.bytes += size
        self.compacted += fresh
        self.rewind_to = seq if self.rewind_to is None else min(self.rewind_to, seq)

    def take_rewind(self) -> int | None:
        """The lowest place a summary was written since the last call (the drainer may have
        passed it already and must go back)."""
        with self._lock:
            seq, self.rewind_to = self.rewind_to, None
        return seq

    def pressure(self) -> float:
        """The queue's share of its byte budget (1.0: events are being compacted)."""
        return self.bytes / self.budget_bytes if self.budget_bytes else 0.0

    def peek(self, after: int = 0, limit: int = 100) -> list[Message]:
        """The oldest queued messages with a sequence above ``after``, in order."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, topic, payload, retain, kind FROM fleet_outbox WHERE seq > ? "
                "ORDER BY seq LIMIT ?", (after, limit)).fetchall()
        return [Message(int(s), str(t), str(p).encode("utf-8"), bool(r), k)
                for s, t, p, r, k in rows]

    def ack(self, seq: int) -> None:
        """The broker has the message: it leaves the queue (FleetError when SQLite fails)."""
        with self._lock:
            try:
                self._delete("seq = ?", (seq,))
            except sqlite3.Error as exc:
                raise FleetError(f"{self.path}: cannot remove an acknowledged message: "
                                 f"{exc}") from None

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
