"""The MQTT connection of a cell or of the office, with paho-mqtt: TLS, last will, reconnects.

A cell's link drains the durable outbox in order with QoS 1 and removes a message only when the
broker has acknowledged it (PUBACK). While the broker is away paho keeps the messages already
handed to it and resends them on reconnect; anything not yet handed over stays in the outbox,
so a power cut loses nothing acknowledged and a receiver can drop repeats by ``msg_id``.
"""

from __future__ import annotations

import json
import logging
import ssl
import threading
import time
from collections.abc import Callable
from typing import Any

from appliance.fleet.errors import BrokerUnreachableError, FleetError, FleetInputError
from appliance.fleet.outbox import Outbox
from appliance.fleet.settings import BrokerSettings

log = logging.getLogger(__name__)

OnMessage = Callable[[str, bytes, bool], None]
#: with a ``commit`` hook, received messages are committed and acknowledged in groups of this
#: many (below mosquitto's default 20 in flight to a client), or after this long
COMMIT_EVERY = 16
COMMIT_AFTER_S = 0.05


def make_client(settings: BrokerSettings, client_id: str) -> Any:
    """A paho client for ``settings`` (TLS files checked first, one line per problem)."""
    import paho.mqtt.client as mqtt

    client = mqtt.Client(callback_api_version=mqtt.CallbackAPIVersion.VERSION2,
                         client_id=client_id, protocol=mqtt.MQTTv5, manual_ack=True)
    tls = settings.tls
    if tls.enabled:
        for what, path in (("CA certificate", tls.ca_file), ("client certificate", tls.cert_file),
                           ("client key", tls.key_file)):
            if not path.is_file():
                raise FleetInputError(path, f"{what} not found (run framewright provision)")
        try:
            client.tls_set(ca_certs=str(tls.ca_file), certfile=str(tls.cert_file),
                           keyfile=str(tls.key_file), cert_reqs=ssl.CERT_REQUIRED,
                           tls_version=ssl.PROTOCOL_TLS_CLIENT)
        except (ssl.SSLError, OSError, ValueError) as exc:
            raise FleetInputError(tls.cert_file, f"unusable TLS files: {exc}") from None
    client.reconnect_delay_set(min_delay=max(1, int(settings.reconnect_min_s)),
                               max_delay=max(1, int(settings.reconnect_max_s)))
    return client


class MqttLink:
    """One connection to the broker, kept up in the background.

    Every paho callback runs guarded: paho re-raises a callback's exception, which ends its
    network thread (the link would look connected and carry nothing). Here the exception is
    logged with its traceback, counted (``callback_errors``, shown on /health) and the
    message it came with is dropped; the link keeps running. Received messages are
    acknowledged only after the receiver returned (paho's manual ack)."""

    def __init__(self, settings: BrokerSettings, client_id: str,
                 subscriptions: tuple[str, ...] = (), on_message: OnMessage | None = None,
                 will: tuple[str, bytes] | None = None,
                 on_connect: Callable[[], None] | None = None,
                 session_expiry_s: int = 0,
                 on_pre_connect: Callable[[], None] | None = None,
                 commit: Callable[[], None] | None = None) -> None:
        self.settings = settings
        self.session_expiry_s = session_expiry_s
        self.client = make_client(settings, client_id)
        self.subscriptions = subscriptions
        self._on_message = on_message
        self._on_connect_hook = on_connect
        self._on_pre_connect = on_pre_connect
        self._commit = commit
        self._unacked: list[tuple[int, int]] = []
        self._commit_lock = threading.Lock()
        self._stopping = threading.Event()
        self.connected = threading.Event()
        self.last_error = ""
        self.connects = 0
        self.callback_errors = 0
        self.last_callback_error = ""
        self.refused = 0
        self.last_refusal = ""
        self._acked: dict[int, tuple[Callable[[], None], Callable[[int], None] | None]] = {}
        self._early: dict[int, Any] = {}
        self._ack_lock = threading.Lock()
        if will is not None:
            self.set_will(*will)
        self.client.on_pre_connect = self._guard("pre_connect", self._pre_connect)
        self.client.on_connect = self._guard("connect", self._connected)
        self.client.on_disconnect = self._guard("disconnect", self._disconnected)
        self.client.on_message = self._guard("message", self._message)
        self.client.on_publish = self._guard("publish", self._published)

    def set_will(self, topic: str, payload: bytes) -> None:
        """The retained last will (used from the next connection on)."""
        self.client.will_set(topic, payload, qos=1, retain=True)

    def _guard(self, name: str, fn: Callable[..., None]) -> Callable[..., None]:
        def guarded(*args: Any) -> None:
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - counted, logged, shown on /health
                self.callback_errors += 1
                self.last_callback_error = f"{name}: {type(exc).__name__}: {exc}"[:300]
                log.exception("MQTT %s callback failed (link kept running)", name)
        return guarded

    # -- paho callbacks (network thread) --------------------------------------------------
    def _pre_connect(self, _client: Any, _userdata: Any) -> None:
        if self._on_pre_connect is not None:
            self._on_pre_connect()

    def _connected(self, client: Any, _userdata: Any, _flags: Any, reason: Any,
                   _props: Any = None) -> None:
        if getattr(reason, "is_failure", False):
            self.last_error = f"connection refused: {reason}"
            log.warning("MQTT broker refused the connection: %s", reason)
            return
        self.connects += 1
        self.last_error = ""
        for topic in self.subscriptions:
            client.subscribe(topic, qos=1)
        self.connected.set()
        log.info("MQTT broker %s:%d connected", self.settings.host, self.settings.port)
        if self._on_connect_hook is not None:
            self._on_connect_hook()

    def _disconnected(self, _client: Any, _userdata: Any, _flags: Any, reason: Any,
                      _props: Any = None) -> None:
        if self.connected.is_set():
            log.warning("MQTT broker disconnected: %s", reason)
        self.connected.clear()
        self.last_error = f"disconnected: {reason}"

    def _message(self, client: Any, _userdata: Any, msg: Any) -> None:
        """The receiver first (it records the message), then the PUBACK: a receiver killed in
        between gets the message again. A message it fails on is acknowledged all the same
        (counted as a callback error): held unacknowledged it would block the session."""
        try:
            if self._on_message is not None:
                self._on_message(str(msg.topic), bytes(msg.payload), bool(msg.retain))
        finally:
            if self._commit is None:
                client.ack(msg.mid, msg.qos)
            else:
                with self._commit_lock:
                    self._unacked.append((msg.mid, msg.qos))
                    full = len(self._unacked) >= COMMIT_EVERY
                if full:
                    self.flush()

    def flush(self) -> None:
        """Commit what the receiver took, then acknowledge those messages (group commit)."""
        with self._commit_lock:
            if not self._unacked:
                return
            assert self._commit is not None
            try:
                self._commit()
            except Exception as exc:  # noqa: BLE001 - unacknowledged: the broker sends them again
                self.callback_errors += 1
                self.last_callback_error = f"commit: {type(exc).__name__}: {exc}"[:300]
                log.exception("fleet messages not committed (they stay unacknowledged)")
                return
            done, self._unacked = self._unacked, []
        for mid, qos in done:
            self.client.ack(mid, qos)

    def _flusher(self) -> None:
        while not self._stopping.wait(COMMIT_AFTER_S):
            self.flush()

    def _published(self, _client: Any, _userdata: Any, mid: int, reason: Any = None,
                   _props: Any = None) -> None:
        with self._ack_lock:
            done = self._acked.pop(mid, None)
            if done is None:
                self._early[mid] = reason
                if len(self._early) > 10_000:  # answers to publishes nobody waits for
                    self._early.clear()
        if done is not None:
            self._answer(reason, done)

    def _answer(self, reason: Any, done: tuple[Callable[[], None],
                                               Callable[[int], None] | None]) -> None:
        if getattr(reason, "is_failure", False):  # PUBACK reason >= 0x80: the broker refused
            code = int(getattr(reason, "value", 0x80))
            self.refused += 1
            self.last_refusal = f"{reason} ({code:#04x})"
            log.warning("MQTT broker refused a message: %s", self.last_refusal)
            if done[1] is not None:
                done[1](code)
        else:
            done[0]()

    # -- use ------------------------------------------------------------------------------
    def start(self, background: bool = True) -> None:
        """Connect in the background; paho reconnects with back-off after any loss.

        With ``session_expiry_s`` the broker keeps this client's subscriptions and queues its
        QoS 1 messages while it is away (and, with persistence, across a broker restart).
        Without ``background`` the caller drives the client (``reconnect``, ``loop_read``,
        ``loop_write``, ``loop_misc``): many links share one thread (the load test)."""
        from paho.mqtt.packettypes import PacketTypes
        from paho.mqtt.properties import Properties

        props = Properties(PacketTypes.CONNECT)
        props.SessionExpiryInterval = self.session_expiry_s
        self.client.connect_async(self.settings.host, self.settings.port,
                                  keepalive=self.settings.keepalive_s,
                                  clean_start=self.session_expiry_s == 0, properties=props)
        if background:
            self.client.loop_start()
        if self._commit is not None:
            threading.Thread(target=self._flusher, name="mqtt-commit", daemon=True).start()

    def wait_connected(self, timeout_s: float) -> None:
        """Block until connected, or raise BrokerUnreachableError."""
        if not self.connected.wait(timeout_s):
            raise BrokerUnreachableError(self.settings.host, self.settings.port,
                                         self.last_error or f"no answer in {timeout_s:g} s")

    def publish(self, topic: str, payload: bytes, retain: bool = False,
                on_ack: Callable[[], None] | None = None,
                on_refused: Callable[[int], None] | None = None,
                expiry_s: int | None = None) -> int:
        """Hand one QoS 1 message to paho; ``on_ack`` runs when the broker acknowledged it,
        ``on_refused`` (with the reason code) when it answered with a failure. The message
        carries its sent time (user property ``sent``) and, with ``expiry_s``, an MQTT 5
        message expiry after which the broker drops it undelivered."""
        from paho.mqtt.packettypes import PacketTypes
        from paho.mqtt.properties import Properties

        props = Properties(PacketTypes.PUBLISH)
        props.UserProperty = [("sent", f"{time.time():.3f}")]
        if expiry_s is not None:
            props.MessageExpiryInterval = max(1, int(expiry_s))
        info = self.client.publish(topic, payload, qos=1, retain=retain, properties=props)
        if on_ack is not None:  # never hold our lock inside paho (it calls back under its own)
            with self._ack_lock:
                early = self._early.pop(info.mid, None)
                if early is None:
                    self._acked[info.mid] = (on_ack, on_refused)
            if early is not None:  # the answer came before the callback was registered
                self._answer(early, (on_ack, on_refused))
        return int(info.mid)

    def pending(self) -> int:
        """Messages handed to paho and not yet acknowledged."""
        with self._ack_lock:
            return len(self._acked)

    def health(self) -> dict[str, Any]:
        """Connection, callback errors and refusals for /health."""
        return {"connected": self.connected.is_set(), "last_error": self.last_error,
                "callback_errors": self.callback_errors,
                "last_callback_error": self.last_callback_error,
                "refused": self.refused, "last_refusal": self.last_refusal}

    def stop(self, status: tuple[str, bytes] | None = None, timeout_s: float = 2.0) -> None:
        """Say goodbye (a retained status) if connected, then disconnect cleanly."""
        if status is not None and self.connected.is_set():
            info = self.client.publish(status[0], status[1], qos=1, retain=True)
            try:
                info.wait_for_publish(timeout_s)
            except (RuntimeError, ValueError):
                pass
        self._stopping.set()
        if self._commit is not None:
            self.flush()
        self.client.disconnect()
        self.client.loop_stop()


class Drainer:
    """Sends an outbox through a link in order, at most ``max_inflight`` unacknowledged.

    A publish the broker refuses (PUBACK >= 0x80, e.g. 0x87 not authorised) keeps its row:
    the drainer rewinds to it and sends it, and what followed it, again in order after a
    back-off (the receiver drops repeats by ``msg_id``), and ``on_refused`` raises the
    attention once per streak. An acknowledgement the queue cannot record (an SQLite error)
    is kept and recorded on the next drain; the message may be sent twice, never lost."""

    def __init__(self, outbox: Outbox, link: MqttLink, max_inflight: int = 20,
                 on_refused: Callable[[int, int], None] | None = None,
                 retry_min_s: float = 1.0, retry_max_s: float = 60.0) -> None:
        self.outbox, self.link, self.max_inflight = outbox, link, max_inflight
        self.on_refused = on_refused
        self.retry_min_s, self.retry_max_s = retry_min_s, retry_max_s
        self.sent = 0
        self.acked = 0
        self.refused = 0
        self.ack_errors = 0
        self.last_ack_error = ""
        self.last_seq = 0
        self._unrecorded: set[int] = set()
        self._rewind: int | None = None
        self._retry_at = 0.0
        self._retry_s = retry_min_s
        self._streak = False
        self._lock = threading.Lock()

    def _ack(self, seq: int) -> Callable[[], None]:
        def done() -> None:
            with self._lock:
                self.acked += 1
                self._unrecorded.add(seq)
                if self._streak and self._rewind is None:
                    self._streak, self._retry_s = False, self.retry_min_s
            self._record()
        return done

    def _refused(self, seq: int) -> Callable[[int], None]:
        def refused(code: int) -> None:
            with self._lock:
                self.refused += 1
                self._rewind = seq if self._rewind is None else min(self._rewind, seq)
                self._retry_at = time.monotonic() + self._retry_s
                self._retry_s = min(self.retry_max_s, self._retry_s * 2)
                first, self._streak = not self._streak, True
            if first and self.on_refused is not None:
                self.on_refused(seq, code)
        return refused

    def _record(self) -> None:
        """Remove acknowledged rows; on an SQLite error keep them for the next try."""
        with self._lock:
            seqs = sorted(self._unrecorded)
        for seq in seqs:
            try:
                self.outbox.ack(seq)
            except FleetError as exc:
                with self._lock:
                    self.ack_errors += 1
                    self.last_ack_error = str(exc)[:300]
                log.warning("fleet queue: acknowledgement kept for a retry: %s", exc)
                return
            with self._lock:
                self._unrecorded.discard(seq)

    def unrecorded(self) -> int:
        """Acknowledged messages whose rows could not be removed yet."""
        with self._lock:
            return len(self._unrecorded)

    def drain(self, budget: int = 1000) -> int:
        """Hand queued messages to the link while connected; returns how many were handed."""
        if self._unrecorded:
            self._record()
        summary = self.outbox.take_rewind()
        with self._lock:
            if summary is not None:
                self.last_seq = min(self.last_seq, summary - 1)
            if self._rewind is not None:
                if time.monotonic() < self._retry_at:
                    return 0
                self.last_seq, self._rewind = min(self.last_seq, self._rewind - 1), None
            skip = set(self._unrecorded)
        handed = 0
        while handed < budget and self.link.connected.is_set():
            room = self.max_inflight - self.link.pending()
            if room <= 0:
                break
            batch = self.outbox.peek(after=self.last_seq, limit=min(room, budget - handed))
            if not batch:
                break
            for msg in batch:
                self.last_seq = msg.seq
                if msg.seq in skip:
                    continue
                self.link.publish(msg.topic, msg.payload, msg.retain, on_ack=self._ack(msg.seq),
                                  on_refused=self._refused(msg.seq),
                                  expiry_s=msg.expiry_s)
                handed += 1
        with self._lock:
            self.sent += handed
        return handed

    def wait_empty(self, timeout_s: float) -> bool:
        """Drain until the outbox is empty (tests, shutdown); True when it is."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.drain()
            if sum(self.outbox.depth().values()) == 0:
                return True
            time.sleep(0.02)
        return False

    def health(self) -> dict[str, Any]:
        """Refusals and unrecorded acknowledgements for /health."""
        with self._lock:
            return {"refused": self.refused, "retrying": self._rewind is not None or self._streak,
                    "ack_errors": self.ack_errors, "last_ack_error": self.last_ack_error,
                    "acks_unrecorded": len(self._unrecorded)}


def link_payload(topics: Any, online: bool, link_seq: int, epoch: str) -> bytes:
    """The retained birth (``online: true``, on connect) or death (the last will, and the
    goodbye) of a cell's link; ``link_seq`` grows with every connection."""
    from appliance.fleet.topics import envelope

    data = {"online": online, "link_seq": link_seq, "epoch": epoch}
    doc = envelope("link", topics.site, topics.cell, data)
    return json.dumps(doc, separators=(",", ":")).encode()
