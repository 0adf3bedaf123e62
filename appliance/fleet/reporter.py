"""What a cell tells the fleet: new events and confirmations from the store, state, plan,
status and metrics from the loop, queued in the outbox at the configured rates."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from appliance.fleet.outbox import Kind, Outbox
from appliance.fleet.settings import FleetSettings
from appliance.fleet.topics import CellTopics, envelope

#: rows taken from the store per tick (a long outage is caught up over a few ticks)
BATCH = 500


@dataclass
class CellSource:
    """Where the reporter reads the cell's documents (the same ones the HTTP API serves)."""

    status: Callable[[], dict[str, Any]]
    state: Callable[[], dict[str, Any] | None]
    plan: Callable[[], dict[str, Any]]
    metrics: Callable[[], dict[str, Any]]


#: keys that change every cycle without anything having happened
VOLATILE = frozenset({"cycle", "uptime_s"})


def _digest(doc: Any) -> str:
    if isinstance(doc, dict):
        doc = {k: v for k, v in doc.items() if k not in VOLATILE}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


class Reporter:
    """Fills the outbox from the store and the loop; everything it queues is durable."""

    def __init__(self, settings: FleetSettings, topics: CellTopics, outbox: Outbox,
                 source: CellSource) -> None:
        self.settings, self.topics, self.outbox, self.source = settings, topics, outbox, source
        self._last_at: dict[str, float] = {}
        self._last_digest: dict[str, str] = {}

    def _doc(self, kind: str, data: Any) -> dict[str, Any]:
        return envelope(kind, self.topics.site, self.topics.cell, data)

    def _events(self) -> tuple[list[tuple[str, Kind, bool, Any]], dict[str, str]]:
        """Stored events and confirmations after the cursors, as queue items."""
        items: list[tuple[str, Kind, bool, Any]] = []
        cursors: dict[str, str] = {}
        start = int(self.outbox.cursor("events") or 0)
        rows = self.outbox.read_table(
            "SELECT id, created, kind, severity, message, data_json FROM events WHERE id > ? "
            "ORDER BY id LIMIT ?", (start, BATCH))
        for eid, created, kind, severity, message, data_json in rows:
            data = {"id": eid, "created": created, "kind": kind, "severity": severity,
                    "message": message, "data": json.loads(data_json or "{}")}
            items.append((self.topics.of("events"), "event", False, self._doc("event", data)))
            cursors["events"] = str(eid)
        start = int(self.outbox.cursor("confirmations") or 0)
        rows = self.outbox.read_table(
            "SELECT id, created, request_id, design_version, component_id, action, who, status "
            "FROM confirmations WHERE id > ? ORDER BY id LIMIT ?", (start, BATCH))
        for row in rows:
            keys = ("id", "created", "request_id", "design_version", "component_id", "action",
                    "who", "status")
            data = dict(zip(keys, row, strict=True))
            items.append((self.topics.of("events"), "event", False,
                          self._doc("confirmation", data)))
            cursors["confirmations"] = str(row[0])
        return items, cursors

    def _due(self, name: str, now: float, every_s: float, doc: Any, on_change: bool) -> bool:
        """Whether ``name`` should be queued now (changed and not too soon, or periodic)."""
        digest = _digest(doc)
        last = self._last_at.get(name)
        changed = digest != self._last_digest.get(name)
        if on_change:
            due = changed and (last is None or now - last >= every_s)
        else:
            due = last is None or now - last >= every_s or changed
        if due:
            self._last_at[name], self._last_digest[name] = now, digest
        return due

    def tick(self, now: float | None = None) -> int:
        """Queue whatever is due; returns how many messages were queued."""
        now = time.monotonic() if now is None else now
        items, cursors = self._events()
        s = self.settings
        status = {"online": True, **self.source.status()}
        if self._due("status", now, s.status_every_s, status, on_change=False):
            items.append((self.topics.of("status"), "telemetry", True,
                          self._doc("status", status)))
        state = self.source.state()
        if state is not None and self._due("state", now, s.state_every_s, state, on_change=True):
            items.append((self.topics.of("state"), "telemetry", False, self._doc("state", state)))
        plan = self.source.plan()
        if self._due("plan", now, s.state_every_s, plan, on_change=True):
            items.append((self.topics.of("plan"), "telemetry", False, self._doc("plan", plan)))
        if now - self._last_at.get("metrics", -1e18) >= s.metrics_every_s:
            self._last_at["metrics"] = now
            metrics = {**self.source.metrics(), "queue": self.outbox.depth()}
            items.append((self.topics.of("metrics"), "telemetry", False,
                          self._doc("metrics", metrics)))
        if items or cursors:
            self.outbox.put(items, cursors)
        return len(items)
