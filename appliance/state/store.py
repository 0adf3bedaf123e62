"""The durable store: one SQLite database (WAL, synchronous=FULL) the service resumes from.

It holds design versions, calibrations, every state and plan change, every crew confirmation
and every event (faults, attention, replanning). A write returns only after SQLite has made it
durable, so anything the service acknowledged survives a power cut or SIGKILL.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from appliance.errors import BadInputError, FramewrightError

SCHEMA_VERSION = 1
PRUNE_BATCH = 2000
#: design keys that say where a design came from, not what it is (ignored when comparing)
PROVENANCE_KEYS = frozenset({"source_file", "source", "imported_at"})

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS design_versions (
  version INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, frame_id TEXT NOT NULL,
  source TEXT NOT NULL, sha256 TEXT NOT NULL, design_json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS calibrations (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, design_version INTEGER,
  t_camera_design TEXT NOT NULL, error_in REAL, source TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS states (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, cycle INTEGER NOT NULL,
  design_version INTEGER, installed TEXT NOT NULL, state_json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS plans (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, cycle INTEGER NOT NULL,
  design_version INTEGER, plan_json TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS confirmations (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, request_id TEXT NOT NULL UNIQUE,
  design_version INTEGER, component_id TEXT NOT NULL,
  action TEXT NOT NULL CHECK (action IN ('installed', 'removed')),
  who TEXT NOT NULL, status TEXT NOT NULL DEFAULT 'active', applied_cycle INTEGER);
CREATE TABLE IF NOT EXISTS events (
  id INTEGER PRIMARY KEY AUTOINCREMENT, created REAL NOT NULL, kind TEXT NOT NULL,
  severity TEXT NOT NULL, message TEXT NOT NULL, data_json TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS confirmations_component ON confirmations (component_id, status);
"""

Severity = Literal["info", "attention", "degraded", "fault"]
#: events kept for good by pruning: what changed the design, the calibration, the software or
#: who did what (the audit trail); the rest (faults, recoveries, replans) ages out
AUDIT_KINDS = ("design", "calibration", "confirmation", "update", "update_refused", "audit",
               "store", "usb")


class StoreError(FramewrightError):
    """The durable store cannot be opened or written."""


class ReplayError(StoreError):
    """A confirmation with this request id was stored before."""

    def __init__(self, request_id: str) -> None:
        self.request_id = request_id
        super().__init__(f"request id {request_id!r} was already used")


@dataclass
class Confirmation:
    """A crew member's statement that a component is installed or removed."""

    id: int
    request_id: str
    component_id: str
    action: Literal["installed", "removed"]
    who: str
    created: float
    design_version: int | None = None
    status: str = "active"
    applied_cycle: int | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the HTTP interface."""
        return dict(self.__dict__)


@dataclass
class Resume:
    """Everything the service needs to carry on where it stopped."""

    design_version: int | None = None
    design_json: dict[str, Any] | None = None
    installed: list[str] | None = None
    cycle: int = 0
    plan: dict[str, Any] | None = None
    calibration: dict[str, Any] | None = None
    confirmations: list[Confirmation] = field(default_factory=list)


class Store:
    """Thread-safe access to the SQLite store; every write is committed before it returns."""

    def __init__(self, path: str | Path, mark_every_s: float = 0.0,
                 clock: Any = time.monotonic) -> None:
        self.path = Path(path)
        self.mark_every_s, self._clock = mark_every_s, clock
        self._last_mark: float | None = None
        self.writes = 0  # committed write transactions (flash wear, `make bench`)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False,
                                       isolation_level=None, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(_SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"{self.path}: cannot open the store: {exc}") from None
        self._lock = threading.Lock()
        version = self._meta("schema_version")
        if version is None:
            self._set_meta("schema_version", str(SCHEMA_VERSION))
        elif int(version) > SCHEMA_VERSION:
            raise StoreError(f"{self.path}: written by a newer schema ({version})")

    # -- plumbing -------------------------------------------------------------------------
    def _write(self, sql: str, args: tuple[Any, ...]) -> int:
        with self._lock:
            self.writes += 1
            try:
                cur = self._db.execute(sql, args)
            except sqlite3.IntegrityError:
                raise
            except sqlite3.Error as exc:
                raise StoreError(f"{self.path}: write failed: {exc}") from None
            return int(cur.lastrowid or 0)

    def _rows(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with self._lock:
            return list(self._db.execute(sql, args).fetchall())

    def _meta(self, key: str) -> str | None:
        rows = self._rows("SELECT value FROM meta WHERE key = ?", (key,))
        return str(rows[0][0]) if rows else None

    def _set_meta(self, key: str, value: str) -> None:
        self._write("INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) "
                    "DO UPDATE SET value = excluded.value", (key, value))

    def mark_cycle(self, cycle: int, force: bool = False) -> bool:
        """Record the last finished loop cycle (resume carries on from it), at most every
        `mark_every_s` (each write is an fsync on the box's flash). True when written."""
        now = self._clock()
        if not force and self._last_mark is not None and now - self._last_mark < self.mark_every_s:
            return False
        self._set_meta("last_cycle", str(cycle))
        self._last_mark = now
        return True

    def prune(self, before: float) -> dict[str, int]:
        """Delete states, plans and events created before `before` (epoch seconds); the
        latest state and plan of each design version (resume), every confirmation,
        calibration, design version and audit event are kept. Returns rows deleted."""
        kinds = ",".join("?" * len(AUDIT_KINDS))
        latest = "AND id NOT IN (SELECT MAX(id) FROM {t} GROUP BY design_version)"
        where = {"states": (latest.format(t="states"), ()), "plans": (latest.format(t="plans"), ()),
                 "events": (f"AND kind NOT IN ({kinds})", AUDIT_KINDS)}
        deleted: dict[str, int] = {}
        for table, (extra, args) in where.items():
            deleted[table] = 0
            while True:  # in batches: the loop's writes wait for one batch at most
                sql = (f"DELETE FROM {table} WHERE id IN (SELECT id FROM {table} WHERE "
                       f"created < ? {extra} LIMIT {PRUNE_BATCH})")
                with self._lock:
                    self.writes += 1
                    try:
                        count = self._db.execute(sql, (before, *args)).rowcount
                    except sqlite3.Error as exc:
                        raise StoreError(f"{self.path}: pruning failed: {exc}") from None
                deleted[table] += count
                if count < PRUNE_BATCH:
                    break
        return deleted

    def check(self) -> None:
        """A quick integrity check (StoreError when the database is damaged)."""
        try:
            result = str(self._rows("PRAGMA quick_check(1)")[0][0])
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: damaged: {exc}") from None
        if result != "ok":
            raise StoreError(f"{self.path}: damaged: {result}")

    def size_bytes(self) -> int:
        """The database and its WAL on disk, bytes (0 for an in-memory store)."""
        total = 0
        for suffix in ("", "-wal", "-shm"):
            try:
                total += Path(str(self.path) + suffix).stat().st_size
            except OSError:
                continue
        return total

    def journal_mode(self) -> str:
        """The SQLite journal mode in force (``wal``)."""
        return str(self._rows("PRAGMA journal_mode")[0][0])

    def close(self) -> None:
        """Checkpoint the WAL and close the database."""
        with self._lock:
            try:
                self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            except sqlite3.Error:
                pass  # a checkpoint is an optimisation; closing must still happen
            self._db.close()

    # -- design versions ------------------------------------------------------------------
    def add_design(self, design_json: dict[str, Any], source: str) -> int:
        """Store a design as a new version (or return the latest version if it is the same)."""
        text = json.dumps(design_json, sort_keys=True)
        content = {k: v for k, v in design_json.items() if k not in PROVENANCE_KEYS}
        digest = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
        latest = self._rows("SELECT version, sha256 FROM design_versions "
                            "ORDER BY version DESC LIMIT 1")
        if latest and latest[0][1] == digest:
            return int(latest[0][0])
        frame_id = str(design_json.get("frame_id", ""))
        return self._write(
            "INSERT INTO design_versions (created, frame_id, source, sha256, design_json) "
            "VALUES (?, ?, ?, ?, ?)", (time.time(), frame_id, source, digest, text))

    def design_versions(self) -> list[dict[str, Any]]:
        """Every stored design version, oldest first (without the design body)."""
        rows = self._rows("SELECT version, created, frame_id, source, sha256 FROM design_versions "
                          "ORDER BY version")
        keys = ("version", "created", "frame_id", "source", "sha256")
        return [dict(zip(keys, r, strict=True)) for r in rows]

    def design(self, version: int | None = None) -> tuple[int, dict[str, Any]] | None:
        """A stored design (the latest when no version is given)."""
        if version is None:
            rows = self._rows("SELECT version, design_json FROM design_versions "
                              "ORDER BY version DESC LIMIT 1")
        else:
            rows = self._rows("SELECT version, design_json FROM design_versions WHERE version = ?",
                              (version,))
        return (int(rows[0][0]), json.loads(rows[0][1])) if rows else None

    # -- calibration ----------------------------------------------------------------------
    def add_calibration(self, t_camera_design: list[list[float]], error_in: float | None,
                        source: str, design_version: int | None = None) -> int:
        """Record a calibration (T_camera_design, metres) and how good it was."""
        return self._write(
            "INSERT INTO calibrations (created, design_version, t_camera_design, error_in, source) "
            "VALUES (?, ?, ?, ?, ?)",
            (time.time(), design_version, json.dumps(t_camera_design), error_in, source))

    def calibration(self) -> dict[str, Any] | None:
        """The latest calibration."""
        rows = self._rows("SELECT id, created, t_camera_design, error_in, source FROM calibrations "
                          "ORDER BY id DESC LIMIT 1")
        if not rows:
            return None
        rid, created, t, err, source = rows[0]
        return {"id": rid, "created": created, "T_camera_design": json.loads(t),
                "error_in": err, "source": source}

    # -- states and plans -----------------------------------------------------------------
    def add_state(self, cycle: int, installed: list[str], state_json: dict[str, Any],
                  design_version: int | None = None) -> int:
        """Record a state change (the installed set and the full state.json)."""
        return self._write(
            "INSERT INTO states (created, cycle, design_version, installed, state_json) "
            "VALUES (?, ?, ?, ?, ?)",
            (time.time(), cycle, design_version, json.dumps(sorted(installed)),
             json.dumps(state_json)))

    def add_plan(self, cycle: int, plan_json: dict[str, Any],
                 design_version: int | None = None) -> int:
        """Record a plan change."""
        return self._write(
            "INSERT INTO plans (created, cycle, design_version, plan_json) VALUES (?, ?, ?, ?)",
            (time.time(), cycle, design_version, json.dumps(plan_json)))

    def count(self, table: Literal["states", "plans", "events", "confirmations",
                                   "design_versions", "calibrations"]) -> int:
        """Number of rows in one table."""
        return int(self._rows(f"SELECT COUNT(*) FROM {table}")[0][0])

    # -- confirmations --------------------------------------------------------------------
    def add_confirmation(self, request_id: str, component_id: str,
                         action: Literal["installed", "removed"], who: str,
                         design_version: int | None = None) -> Confirmation:
        """Durably store a confirmation; an earlier one for the same component is superseded."""
        if action not in ("installed", "removed"):
            raise BadInputError("confirmation", f"action must be installed or removed: {action!r}")
        now = time.time()
        with self._lock:
            try:
                self.writes += 1
                self._db.execute("BEGIN IMMEDIATE")
                self._db.execute("UPDATE confirmations SET status = 'superseded' "
                                 "WHERE component_id = ? AND status = 'active'", (component_id,))
                cur = self._db.execute(
                    "INSERT INTO confirmations (created, request_id, design_version, component_id,"
                    " action, who) VALUES (?, ?, ?, ?, ?, ?)",
                    (now, request_id, design_version, component_id, action, who))
                self._db.execute("COMMIT")
            except sqlite3.IntegrityError:
                self._db.execute("ROLLBACK")
                raise ReplayError(request_id) from None
            except sqlite3.Error as exc:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise StoreError(f"{self.path}: cannot store the confirmation: {exc}") from None
        return Confirmation(int(cur.lastrowid or 0), request_id, component_id, action, who, now,
                            design_version)

    def request_seen(self, request_id: str) -> bool:
        """Whether a confirmation with this request id exists."""
        return bool(self._rows("SELECT 1 FROM confirmations WHERE request_id = ?", (request_id,)))

    def set_confirmation_status(self, confirmation_id: int, status: str,
                                applied_cycle: int | None = None) -> None:
        """Mark a confirmation applied, contradicted (perception won) or superseded."""
        self._write("UPDATE confirmations SET status = ?, applied_cycle = COALESCE(?, applied_cycle)"
                    " WHERE id = ?", (status, applied_cycle, confirmation_id))

    def confirmations(self, active_only: bool = False, limit: int = 1000) -> list[Confirmation]:
        """Confirmations, oldest first."""
        where = "WHERE status = 'active'" if active_only else ""
        rows = self._rows(
            "SELECT id, request_id, component_id, action, who, created, design_version, status, "
            f"applied_cycle FROM confirmations {where} ORDER BY id DESC LIMIT ?", (limit,))
        return [Confirmation(*r) for r in reversed(rows)]

    # -- events ---------------------------------------------------------------------------
    def add_event(self, kind: str, severity: Severity, message: str,
                  data: dict[str, Any] | None = None) -> dict[str, Any]:
        """Record an event (fault, attention, replanning, design update, ...)."""
        now = time.time()
        eid = self._write(
            "INSERT INTO events (created, kind, severity, message, data_json) VALUES (?, ?, ?, ?, ?)",
            (now, kind, severity, message, json.dumps(data or {})))
        return {"id": eid, "created": now, "kind": kind, "severity": severity,
                "message": message, "data": data or {}}

    def events(self, limit: int = 100, kind: str | None = None) -> list[dict[str, Any]]:
        """The most recent events, oldest first."""
        where, args = ("WHERE kind = ?", (kind, limit)) if kind else ("", (limit,))
        rows = self._rows(f"SELECT id, created, kind, severity, message, data_json FROM events "
                          f"{where} ORDER BY id DESC LIMIT ?", args)
        return [{"id": r[0], "created": r[1], "kind": r[2], "severity": r[3], "message": r[4],
                 "data": json.loads(r[5])} for r in reversed(rows)]

    # -- resume ---------------------------------------------------------------------------
    def resume(self) -> Resume:
        """The latest design, state, plan, calibration and the active confirmations."""
        out = Resume()
        found = self.design()
        if found:
            out.design_version, out.design_json = found
        rows = self._rows("SELECT cycle, installed FROM states WHERE design_version IS ? "
                          "ORDER BY id DESC LIMIT 1", (out.design_version,))
        if rows:
            out.cycle, out.installed = int(rows[0][0]), json.loads(rows[0][1])
        rows = self._rows("SELECT cycle, plan_json FROM plans WHERE design_version IS ? "
                          "ORDER BY id DESC LIMIT 1", (out.design_version,))
        if rows:
            out.cycle = max(out.cycle, int(rows[0][0]))
            out.plan = json.loads(rows[0][1])
        last = self._meta("last_cycle")
        if last is not None and out.design_version is not None:
            out.cycle = max(out.cycle, int(last))
        out.calibration = self.calibration()
        out.confirmations = [c for c in self.confirmations(active_only=True)
                             if c.design_version in (None, out.design_version)]
        return out
