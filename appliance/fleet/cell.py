"""The fleet link of one cell inside the service: reporter, outbox and MQTT link on one thread.

The thread is supervised: any exception in a tick is logged, counted (``/health``) and the tick
retried after a back-off, so the link never dies silently. On each connection the cell says
it is online (a retained birth on ``link`` with a sequence number); the last will on the same
topic is its death with the same number, so the page can tell a late will from a new birth."""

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
from appliance.fleet.link import Drainer, MqttLink, link_payload
from appliance.fleet.outbox import Outbox
from appliance.fleet.reporter import CellSource, Reporter
from appliance.fleet.settings import FleetSettings
from appliance.fleet.topics import LINK, OFFERED, CellTopics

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
        self.outbox = Outbox(store_path, settings.queue_telemetry_max,
                             settings.queue_budget_mb * 1024 * 1024, settings.queue_max_age_days
                             * 86400)
        self.reporter = Reporter(settings, self.topics, self.outbox, source)
        subs = (self.topics.of(OFFERED),) if settings.accept_designs and on_offer else ()
        self.link = MqttLink(settings.broker, f"framewright-{site}-{settings.cell}", subs,
                             self._message, on_connect=self._born,
                             on_pre_connect=self._next_link_seq)
        self.drainer = Drainer(self.outbox, self.link, settings.max_inflight, self._refused)
        self.on_offer, self.on_event = on_offer, on_event
        self.link_seq = int(self.outbox.cursor("link_seq") or 0)
        self.thread_errors = 0
        self.last_thread_error = ""
        self._backoff_s = settings.tick_s
        self._pressed = False
        self._offers: queue.Queue[tuple[str, bytes]] = queue.Queue(maxsize=8)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.offers_refused = 0
        self.offers_taken = 0
        self.offers_cleared = 0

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

    def _death(self) -> tuple[str, bytes]:
        return (self.topics.of(LINK), link_payload(self.topics, False, self.link_seq,
                                                   self.outbox.epoch))

    def _next_link_seq(self) -> None:
        """Before each connection: a new link sequence number, and the will with it."""
        self.link_seq += 1
        self.outbox.set_cursor("link_seq", str(self.link_seq))
        self.link.set_will(*self._death())

    def _born(self) -> None:
        self.link.publish(self.topics.of(LINK), link_payload(self.topics, True, self.link_seq,
                                                             self.outbox.epoch), retain=True)

    def _refused(self, seq: int, code: int) -> None:
        self._event("fault", "attention", f"the broker refused a fleet message ({code:#04x}); "
                    "it is kept and sent again in order", {"part": "fleet", "seq": seq,
                                                           "reason_code": code})

    def _check_pressure(self) -> None:
        """An attention before the queue's disk budget is reached (once per crossing)."""
        pressure = self.outbox.pressure()
        if pressure >= self.outbox.warn_at and not self._pressed:
            self._pressed = True
            self._event("fault", "attention", f"the fleet queue holds {pressure:.0%} of its disk "
                        "budget: the broker has been away long; the oldest events will be "
                        "compacted", {"part": "fleet", "bytes": self.outbox.bytes})
        elif pressure < self.outbox.warn_at * 0.9 and self._pressed:
            self._pressed = False
            self._event("fault", "info", "the fleet queue is back under its disk budget",
                        {"part": "fleet"})

    def _handle_offer(self, topic: str, payload: bytes) -> None:
        digest = hashlib.sha256(payload).hexdigest()
        if self.outbox.cursor("offer_sha256") == digest:
            self._clear_offer(topic)
            return  # the retained offer again after a reconnect
        self._take_offer(topic, payload, digest)
        # only now: a crash while the offer was handled brings it back (it is retained)
        self.outbox.set_cursor("offer_sha256", digest)
        self._clear_offer(topic)

    def _clear_offer(self, topic: str) -> None:
        """Answered: the retained offer goes, so no reconnect downloads it again."""
        def cleared() -> None:
            self.offers_cleared += 1
        self.link.publish(topic, b"", retain=True, on_ack=cleared)

    def _take_offer(self, topic: str, payload: bytes, digest: str) -> None:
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
                self._check_pressure()
                self._backoff_s = self.settings.tick_s
            except Exception as exc:  # noqa: BLE001 - supervised: counted, shown, retried
                self.thread_errors += 1
                self.last_thread_error = f"{type(exc).__name__}: {exc}"[:300]
                if isinstance(exc, FleetError):  # a full disk: the store reports it too
                    log.error("fleet link: %s (retried in %.1f s)", exc, self._backoff_s)
                else:
                    log.exception("fleet link tick failed (retried in %.1f s)", self._backoff_s)
                self._stop.wait(self._backoff_s)
                self._backoff_s = min(60.0, self._backoff_s * 2)
                continue
            self._stop.wait(self.settings.tick_s)

    def start(self, background: bool = True) -> None:
        """Connect in the background and start the fleet thread (without ``background`` the
        caller drives the link and calls :meth:`step`)."""
        self.link.start(background)
        if not background:
            return
        self._thread = threading.Thread(target=self._run, name="fleet", daemon=True)
        self._thread.start()

    def health(self) -> dict[str, Any]:
        """Link state and queue depth for /health."""
        depth = self.outbox.depth()
        link = self.link.health()
        return {"enabled": True, "connected": link["connected"],
                "broker": f"{self.settings.broker.host}:{self.settings.broker.port}",
                "topic": self.topics.root, "last_error": link["last_error"],
                "queue": depth, "queued": sum(depth.values()),
                "queue_bytes": self.outbox.bytes, "queue_budget": round(self.outbox.pressure(), 3),
                "unacknowledged": self.link.pending(), "link_seq": self.link_seq,
                "callback_errors": link["callback_errors"],
                "last_callback_error": link["last_callback_error"],
                "thread_alive": self._thread is not None and self._thread.is_alive(),
                "thread_errors": self.thread_errors, "last_thread_error": self.last_thread_error,
                **self.drainer.health(), "last_refusal": link["last_refusal"]}

    def counters(self) -> dict[str, int]:
        """Counters for /metrics."""
        return {"sent": self.drainer.sent, "acked": self.drainer.acked,
                "dropped": self.outbox.dropped, "compacted": self.outbox.compacted,
                "coalesced": self.outbox.coalesced, "connects": self.link.connects,
                "refused": self.drainer.refused, "callback_errors": self.link.callback_errors,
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
        self.link.stop(self._death())
        self.outbox.close()

