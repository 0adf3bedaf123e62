"""The update ledger: every bundle seen and every design version's life, in the store's file.

It lives in its own tables of the service's SQLite database (its own connection, WAL), so
the store's schema is untouched: pending, active, good, inactive and refused entries, who
accepted them, and what the USB watcher has already seen (remembered across restarts).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.updates.errors import UpdateError

_SCHEMA = """
CREATE TABLE IF NOT EXISTS update_entries (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, kind TEXT NOT NULL,
  version TEXT NOT NULL, origin TEXT NOT NULL, bundle_sha256 TEXT NOT NULL,
  status TEXT NOT NULL, frame_id TEXT, design_json TEXT, design_version INTEGER,
  accepted_by TEXT, accepted_at REAL, activated_at REAL, good_at REAL,
  healthy_cycles INTEGER NOT NULL DEFAULT 0, problem TEXT, note TEXT);
CREATE TABLE IF NOT EXISTS update_seen (
  key TEXT PRIMARY KEY, created REAL NOT NULL, outcome TEXT NOT NULL);
"""

#: statuses an entry moves through
STATUSES = ("pending", "active", "inactive", "refused")


@dataclass
class Entry:
    """One design version the box knows of (a bundle, or the configured design)."""

    id: int
    created: float
    kind: str
    version: str
    origin: str
    bundle_sha256: str
    status: str
    frame_id: str | None
    design_version: int | None
    accepted_by: str | None
    accepted_at: float | None
    activated_at: float | None
    good_at: float | None
    healthy_cycles: int
    problem: str | None
    note: str | None

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the page and the API."""
        out = dict(self.__dict__)
        out["good"] = self.good_at is not None
        return out


_COLUMNS = ("id, created, kind, version, origin, bundle_sha256, status, frame_id, design_version, "
            "accepted_by, accepted_at, activated_at, good_at, healthy_cycles, problem, note")


class Ledger:
    """Thread-safe access to the update tables; every write is committed before it returns."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._db = sqlite3.connect(str(self.path), check_same_thread=False,
                                       isolation_level=None, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            raise UpdateError(f"{self.path}: cannot open the update ledger: {exc}") from None
        self._lock = threading.Lock()

    def _exec(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Cursor:
        with self._lock:
            try:
                return self._db.execute(sql, args)
            except sqlite3.Error as exc:
                raise UpdateError(f"{self.path}: update ledger: {exc}") from None

    def add(self, kind: str, version: str, origin: str, bundle_sha256: str, status: str,
            frame_id: str | None = None, design: dict[str, Any] | None = None,
            problem: str | None = None, note: str | None = None,
            design_version: int | None = None) -> Entry:
        """Record a new entry."""
        cur = self._exec(
            "INSERT INTO update_entries (created, kind, version, origin, bundle_sha256, status, "
            "frame_id, design_json, design_version, problem, note) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (time.time(), kind, version, origin, bundle_sha256, status, frame_id,
             json.dumps(design) if design is not None else None, design_version, problem, note))
        entry = self.get(int(cur.lastrowid or 0))
        assert entry is not None
        return entry

    def get(self, entry_id: int) -> Entry | None:
        """One entry by id."""
        rows = self._exec(f"SELECT {_COLUMNS} FROM update_entries WHERE id = ?",
                          (entry_id,)).fetchall()
        return Entry(*rows[0]) if rows else None

    def entries(self, limit: int = 200) -> list[Entry]:
        """Entries, newest first."""
        rows = self._exec(f"SELECT {_COLUMNS} FROM update_entries ORDER BY id DESC LIMIT ?",
                          (limit,)).fetchall()
        return [Entry(*r) for r in rows]

    def design(self, entry_id: int) -> dict[str, Any] | None:
        """The stored design of an entry."""
        rows = self._exec("SELECT design_json FROM update_entries WHERE id = ?",
                          (entry_id,)).fetchall()
        return json.loads(rows[0][0]) if rows and rows[0][0] else None

    def active(self, kind: str = "design") -> Entry | None:
        """The entry of a kind in force."""
        rows = self._exec(f"SELECT {_COLUMNS} FROM update_entries WHERE status = 'active' "
                          "AND kind = ? ORDER BY activated_at DESC LIMIT 1", (kind,)).fetchall()
        return Entry(*rows[0]) if rows else None

    def by_status(self, status: str, kind: str | None = "design") -> list[Entry]:
        """Entries with one status (of one kind, None: any), oldest first."""
        rows = self._exec(f"SELECT {_COLUMNS} FROM update_entries WHERE status = ? AND "
                          "(? IS NULL OR kind = ?) ORDER BY id", (status, kind, kind)).fetchall()
        return [Entry(*r) for r in rows]

    def highest(self, kind: str) -> str | None:
        """The highest version of a kind ever staged (the anti-rollback floor)."""
        from appliance.updates.bundle import version_key

        rows = self._exec("SELECT version FROM update_entries WHERE kind = ? AND "
                          "status != 'refused' AND bundle_sha256 != ''", (kind,)).fetchall()
        versions = [r[0] for r in rows]
        return max(versions, key=version_key) if versions else None

    def find_bundle(self, bundle_sha256: str) -> Entry | None:
        """The entry staged from this exact bundle, if any."""
        rows = self._exec(f"SELECT {_COLUMNS} FROM update_entries WHERE bundle_sha256 = ? AND "
                          "status != 'refused' ORDER BY id LIMIT 1", (bundle_sha256,)).fetchall()
        return Entry(*rows[0]) if rows else None

    def activate(self, entry_id: int, design_version: int | None, who: str) -> None:
        """Make an entry the one of its kind in force; the previous one stays, inactive."""
        now = time.time()
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.execute("UPDATE update_entries SET status = 'inactive' "
                                 "WHERE status = 'active' AND kind = (SELECT kind FROM "
                                 "update_entries WHERE id = ?)", (entry_id,))
                self._db.execute(
                    "UPDATE update_entries SET status = 'active', design_version = ?, "
                    "accepted_by = ?, accepted_at = ?, activated_at = ?, healthy_cycles = 0 "
                    "WHERE id = ?", (design_version, who, now, now, entry_id))
                self._db.execute("COMMIT")
            except sqlite3.Error as exc:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise UpdateError(f"{self.path}: cannot activate entry {entry_id}: {exc}") from None

    def healthy_cycle(self, entry_id: int, good_after: int) -> bool:
        """Count one healthy cycle; True when this made the entry good."""
        self._exec("UPDATE update_entries SET healthy_cycles = healthy_cycles + 1 WHERE id = ?",
                   (entry_id,))
        cur = self._exec("UPDATE update_entries SET good_at = ? WHERE id = ? AND good_at IS NULL "
                         "AND healthy_cycles >= ?", (time.time(), entry_id, good_after))
        return cur.rowcount > 0

    def mark_good(self, entry_id: int) -> None:
        """Mark an entry good now (software: root's updater decided it)."""
        self._exec("UPDATE update_entries SET good_at = ? WHERE id = ? AND good_at IS NULL",
                   (time.time(), entry_id))

    def set_status(self, entry_id: int, status: str, problem: str | None = None) -> None:
        """Change an entry's status (e.g. a pending design the crew turned down)."""
        self._exec("UPDATE update_entries SET status = ?, problem = COALESCE(?, problem) "
                   "WHERE id = ?", (status, problem, entry_id))

    def seen(self, key: str) -> str | None:
        """What happened to a file the USB watcher saw before (None if new)."""
        rows = self._exec("SELECT outcome FROM update_seen WHERE key = ?", (key,)).fetchall()
        return str(rows[0][0]) if rows else None

    def remember(self, key: str, outcome: str) -> None:
        """Remember a file the USB watcher looked at."""
        self._exec("INSERT INTO update_seen (key, created, outcome) VALUES (?, ?, ?) "
                   "ON CONFLICT(key) DO UPDATE SET outcome = excluded.outcome",
                   (key, time.time(), outcome))

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()
