"""Crew PIN sessions kept in the store's SQLite file (only their SHA-256), so that a phone
stays logged in when the service restarts."""

from __future__ import annotations

import hashlib
import sqlite3
import threading
import time
from pathlib import Path

_SCHEMA = """CREATE TABLE IF NOT EXISTS crew_sessions (
  digest TEXT PRIMARY KEY, label TEXT NOT NULL, expires REAL NOT NULL);"""


def digest(session: str) -> str:
    """What is stored of a session id (a leaked database gives no session)."""
    return hashlib.sha256(session.encode()).hexdigest()


class SessionKeeper:
    """Durable sessions: save at login, find after a restart, expired ones dropped."""

    def __init__(self, path: str | Path) -> None:
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None,
                                   timeout=10.0)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(_SCHEMA)
        self._lock = threading.Lock()

    def save(self, session: str, label: str, expires: float) -> None:
        """Remember a new session (wall-clock expiry)."""
        with self._lock:
            self._db.execute("DELETE FROM crew_sessions WHERE expires < ?", (time.time(),))
            self._db.execute("INSERT OR REPLACE INTO crew_sessions VALUES (?, ?, ?)",
                             (digest(session), label, expires))

    def find(self, session: str) -> tuple[float, str] | None:
        """(wall-clock expiry, label) of a live session, or None."""
        with self._lock:
            rows = self._db.execute("SELECT expires, label FROM crew_sessions WHERE digest = ?",
                                    (digest(session),)).fetchall()
        if not rows or rows[0][0] <= time.time():
            return None
        return float(rows[0][0]), str(rows[0][1])

    def close(self) -> None:
        """Close the connection."""
        with self._lock:
            self._db.close()
