"""Crew access kept in the store's SQLite file so that it survives a restart: PIN sessions
(only their SHA-256, and a tag tying each to the PIN it was made with) and each client's
failed attempts and lock-out."""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

_SCHEMA = """
CREATE TABLE IF NOT EXISTS crew_sessions (
  digest TEXT PRIMARY KEY, label TEXT NOT NULL, expires REAL NOT NULL);
CREATE TABLE IF NOT EXISTS crew_lockouts (
  client TEXT PRIMARY KEY, failures TEXT NOT NULL, lockouts INTEGER NOT NULL,
  locked_until REAL NOT NULL, last REAL NOT NULL);
"""


def digest(session: str) -> str:
    """What is stored of a session id (a leaked database gives no session)."""
    return hashlib.sha256(session.encode()).hexdigest()


class SessionKeeper:
    """Durable sessions (save at login, find after a restart, delete at logout; expired ones
    and ones made with another PIN dropped) and durable per-client lock-outs."""

    def __init__(self, path: str | Path) -> None:
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None,
                                   timeout=10.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.executescript(_SCHEMA)
        columns = {r[1] for r in self._db.execute("PRAGMA table_info(crew_sessions)")}
        if "pin_tag" not in columns:  # sessions from before: no tag, so never valid again
            self._db.execute("ALTER TABLE crew_sessions ADD COLUMN pin_tag TEXT")
        self._lock = threading.Lock()

    def save(self, session: str, label: str, expires: float, pin_tag: str = "") -> None:
        """Remember a new session (wall-clock expiry)."""
        with self._lock:
            self._db.execute("DELETE FROM crew_sessions WHERE expires < ?", (time.time(),))
            self._db.execute("INSERT OR REPLACE INTO crew_sessions VALUES (?, ?, ?, ?)",
                             (digest(session), label, expires, pin_tag))

    def find(self, session: str, pin_tag: str = "") -> tuple[float, str] | None:
        """(wall-clock expiry, label) of a live session made with this PIN, or None."""
        with self._lock:
            rows = self._db.execute("SELECT expires, label, pin_tag FROM crew_sessions "
                                    "WHERE digest = ?", (digest(session),)).fetchall()
        if not rows or rows[0][0] <= time.time():
            return None
        if (rows[0][2] or "") != pin_tag:  # the PIN changed since: the session is revoked
            self.delete(session)
            return None
        return float(rows[0][0]), str(rows[0][1])

    def delete(self, session: str) -> bool:
        """Forget one session (logout); True when it was stored."""
        with self._lock:
            cur = self._db.execute("DELETE FROM crew_sessions WHERE digest = ?",
                                   (digest(session),))
        return cur.rowcount > 0

    def save_client(self, client: str, rec: Any) -> None:
        """Store one client's failures and lock-out (appliance.service.auth.ClientRecord)."""
        with self._lock:
            self._db.execute("INSERT OR REPLACE INTO crew_lockouts VALUES (?, ?, ?, ?, ?)",
                             (client, json.dumps(rec.failures), rec.lockouts, rec.locked_until,
                              rec.last))

    def forget_client(self, client: str) -> None:
        """Drop a client's record (it logged in, or the table is full)."""
        with self._lock:
            self._db.execute("DELETE FROM crew_lockouts WHERE client = ?", (client,))

    def lockouts(self, since: float, now: float) -> list[tuple[str, Any]]:
        """Clients seen since `since` or still locked out at `now` (wall clock), least recent
        first; older records are deleted."""
        from appliance.service.auth import ClientRecord

        with self._lock:
            self._db.execute("DELETE FROM crew_lockouts WHERE last < ? AND locked_until < ?",
                             (since, now))
            rows = self._db.execute("SELECT client, failures, lockouts, locked_until, last "
                                    "FROM crew_lockouts ORDER BY last").fetchall()
        return [(c, ClientRecord(list(json.loads(f)), int(n), float(u), float(t)))
                for c, f, n, u, t in rows]

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()
