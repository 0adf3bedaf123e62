"""The fleet link of one cell inside the service: reporter, outbox and MQTT link on one thread."""

from __future__ import annotations

import hashlib
import logging
import queue
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from appliance.errors import FramewrightError
from appliance.fleet.errors import FleetError
from appliance.fleet.link import Drainer, MqttLink, status_payload
from appliance.fleet.outbox import Outbox
from appliance.fleet.reporter import CellSource, Reporter
from appliance.fleet.settings import FleetSettings
from appliance.fleet.topics import OFFERED, CellTopics

log = logging.getLogger(__name__)

#: an offered bundle bigger than this is refused unread
MAX_OFFER_BYTES = 64 * 1024 * 1024
#: (bundle bytes, origin "mqtt:<topic>") -> anything; verifies and stages the bundle exactly as
#: a USB stick's, and raises FramewrightError after recording and reporting a refusal itself
OfferHandler = Callable[[bytes, str], object]
EventSink = Callable[[str, str, str, dict[str, Any]], None]


class CellLink:
    """Keeps the cell's outbox filled and drained, and takes design offers from the broker."""

    def __init__(self, settings: FleetSettings, site: str, store_path: Path, source: CellSource,
                 on_offer: OfferHandler | None = None, on_event: EventSink | None = None) -> None:
        self.settings = settings
        self.topics = CellTopics(settings.broker.topic_prefix, site, settings.cell)
        self.outbox = Outbox(store_path, settings.queue_telemetry_max)
        self.reporter = Reporter(settings, self.topics, self.outbox, source)
        subs = (self.topics.of(OFFERED),) if settings.accept_designs and on_offer else ()
        self.link = MqttLink(settings.broker, f"framewright-{site}-{settings.cell}", subs,
                             self._message, will=(self.topics.of("status"),
                                                  status_payload(site, settings.cell, False)))
        self.drainer = Drainer(self.outbox, self.link, settings.max_inflight)
        self.on_offer, self.on_event = on_offer, on_event
        self._offers: queue.Queue[tuple[str, bytes]] = queue.Queue(maxsize=8)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.offers_refused = 0
        self.offers_taken = 0

    def _message(self, topic: str, payload: bytes, _retain: bool) -> None:
        if not payload:  # an emptied retained offer
            return
        try:
            self._offers.put_nowait((topic, payload))
        except queue.Full:
            log.warning("design offers arrive faster than they can be checked; one dropped")

    def _event(self, kind: str, severity: str, message: str, data: dict[str, Any]) -> None:
        if self.on_event is not None:
            self.on_event(kind, severity, message, data)

    def _handle_offer(self, topic: str, payload: bytes) -> None:
        digest = hashlib.sha256(payload).hexdigest()
        if self.outbox.cursor("offer_sha256") == digest:
            return  # the retained offer again after a reconnect
        self.outbox.set_cursor("offer_sha256", digest)
        data = {"topic": topic, "sha256": digest, "bytes": len(payload), "source": "mqtt"}
        if len(payload) > MAX_OFFER_BYTES or self.on_offer is None:
            self.offers_refused += 1
            self._event("update_refused", "attention",
                        f"design offered over MQTT refused: {len(payload)} bytes is too big", data)
            return
        try:
            self.on_offer(payload, f"mqtt:{topic}")
            self.offers_taken += 1
        except FramewrightError as exc:  # the update path has stored and shown the refusal
            self.offers_refused += 1
            log.warning("design offered on %s refused: %s", topic, exc)

    def step(self) -> None:
        """One tick: queue what is due, hand queued messages to the broker, check offers."""
        self.reporter.tick()
        self.drainer.drain()
        while True:
            try:
                topic, payload = self._offers.get_nowait()
            except queue.Empty:
                break
            self._handle_offer(topic, payload)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.step()
            except FleetError as exc:  # a full disk: the service's store reports it too
                log.error("fleet link: %s", exc)
            self._stop.wait(self.settings.tick_s)

    def start(self) -> None:
        """Connect in the background and start the fleet thread."""
        self.link.start()
        self._thread = threading.Thread(target=self._run, name="fleet", daemon=True)
        self._thread.start()

    def health(self) -> dict[str, Any]:
        """Link state and queue depth for /health."""
        depth = self.outbox.depth()
        return {"enabled": True, "connected": self.link.connected.is_set(),
                "broker": f"{self.settings.broker.host}:{self.settings.broker.port}",
                "topic": self.topics.root, "last_error": self.link.last_error,
                "queue": depth, "queued": sum(depth.values()),
                "unacknowledged": self.link.pending()}

    def counters(self) -> dict[str, int]:
        """Counters for /metrics."""
        return {"sent": self.drainer.sent, "acked": self.drainer.acked,
                "dropped": self.outbox.dropped, "connects": self.link.connects,
                "offers_taken": self.offers_taken, "offers_refused": self.offers_refused}

    def stop(self) -> None:
        """Flush briefly, say 'offline' (retained) and disconnect."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        try:
            self.reporter.tick()
            self.drainer.wait_empty(1.0)
        except FleetError as exc:
            log.error("fleet link at stop: %s", exc)
        site, cell = self.topics.site, self.topics.cell
        self.link.stop((self.topics.of("status"), status_payload(site, cell, False)))
        self.outbox.close()

