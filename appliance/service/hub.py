"""Live updates for /events: a ring of recent events fanned out to server-sent-event clients.

Each event has a `seq` (this run only) and, when it was stored, `id` = its row in the store's
events table, so SSE ids are monotonic across restarts and a browser that reconnects with
Last-Event-ID is sent what it missed from the store. Events not stored (cycle summaries)
carry no SSE id; the page re-reads /status when it reconnects.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import threading
import time
from collections import deque
from typing import Any

from sse_starlette import ServerSentEvent

#: line ends of the event stream
SSE_SEP = "\n"


class EventHub:
    """Thread-safe publish from the loop; each SSE client reads from its own asyncio queue."""

    def __init__(self, history: int = 200) -> None:
        self._recent: deque[dict[str, Any]] = deque(maxlen=history)
        self._subscribers: list[tuple[asyncio.AbstractEventLoop, asyncio.Queue[dict[str, Any]]]] = []
        self._lock = threading.Lock()
        self._seq = itertools.count(1)

    def publish(self, kind: str, data: dict[str, Any],
                event_id: int | None = None) -> dict[str, Any]:
        """Send an event to every client and keep it for late-comers (`event_id`: store row)."""
        with self._lock:
            event = {"seq": next(self._seq), "id": event_id, "kind": kind, "time": time.time(),
                     "data": data}
            self._recent.append(event)
            subscribers = list(self._subscribers)
        for loop, queue in subscribers:
            try:
                loop.call_soon_threadsafe(queue.put_nowait, event)
            except RuntimeError:  # the client's event loop has closed
                self.unsubscribe(queue)
        return event

    def recent(self, after_seq: int = 0, kinds: set[str] | None = None) -> list[dict[str, Any]]:
        """Kept events published after `after_seq`."""
        with self._lock:
            return [e for e in self._recent
                    if e["seq"] > after_seq and (kinds is None or e["kind"] in kinds)]

    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        """A queue that receives every event published from now on (call inside a coroutine)."""
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=1000)
        with self._lock:
            self._subscribers.append((asyncio.get_running_loop(), queue))
        return queue

    def unsubscribe(self, queue: asyncio.Queue[dict[str, Any]]) -> None:
        """Stop delivering to a queue."""
        with self._lock:
            self._subscribers = [(lp, q) for lp, q in self._subscribers if q is not queue]

    @property
    def clients(self) -> int:
        """Connected SSE clients."""
        with self._lock:
            return len(self._subscribers)


def sse_event(event: dict[str, Any]) -> ServerSentEvent:
    """One server-sent event: id (stored events only), event name and JSON data."""
    eid = event.get("id")
    return ServerSentEvent(json.dumps(event), event=event["kind"],
                           id=None if eid is None else str(eid), sep=SSE_SEP)


def stored_event(row: dict[str, Any]) -> dict[str, Any]:
    """A row of the store's events table as the hub would have published it."""
    return {"seq": 0, "id": row["id"], "kind": row["kind"], "time": row["created"], "data": row}
