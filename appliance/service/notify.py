"""systemd notification (Type=notify): READY, STATUS, WATCHDOG, STOPPING.

Uses systemd-python's `daemon.notify` when installed; otherwise writes the datagram itself.
Without $NOTIFY_SOCKET (not started by systemd) every call is a plain no-op.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections import deque

log = logging.getLogger(__name__)


def _raw_notify(address: str, message: str) -> bool:
    """Send one sd_notify datagram to the socket systemd named."""
    if address.startswith("@"):
        address = "\0" + address[1:]  # abstract namespace
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(address)
            sock.send(message.encode(), socket.MSG_DONTWAIT)  # never block the loop
        except OSError as exc:
            log.warning("sd_notify to %r failed: %s", address, exc)
            return False
    return True


class Notifier:
    """Tells systemd how the service is doing; a no-op outside systemd."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self.address = env.get("NOTIFY_SOCKET") or None
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        watched = usec is not None and (pid is None or pid == str(os.getpid()))
        self.watchdog_s: float | None = int(usec) / 1e6 if watched and usec else None
        self._last_ping = 0.0
        self._busy_since: float | None = None
        self._pinger: threading.Thread | None = None
        self._stop = threading.Event()
        self.sent: deque[str] = deque(maxlen=200)  # the latest notices (tests, debugging)
        self._daemon = None
        if self.address:
            try:
                from systemd import daemon  # systemd-python, optional

                self._daemon = daemon
            except ImportError:
                self._daemon = None

    @property
    def enabled(self) -> bool:
        """Whether the process runs under systemd with a notify socket."""
        return self.address is not None

    def notify(self, message: str) -> bool:
        """Send a raw notification (``KEY=value`` lines)."""
        if not self.address:
            return False
        self.sent.append(message)
        if self._daemon is not None and os.environ.get("NOTIFY_SOCKET") == self.address:
            return bool(self._daemon.notify(message))
        return _raw_notify(self.address, message)

    def ready(self, status: str = "running") -> bool:
        """The service is up: systemd considers start-up done."""
        return self.notify(f"READY=1\nSTATUS={status}")

    def status(self, text: str) -> bool:
        """A one-line status shown by `systemctl status`."""
        return self.notify(f"STATUS={' '.join(text.split())[:200]}")

    def watchdog(self, force: bool = False) -> bool:
        """The loop starts a cycle: with the liveness thread running this only marks the loop
        busy (the thread pings); without it, ping (at most every half interval)."""
        now = time.monotonic()
        if self._pinger is not None and not force:
            self._busy_since = now
            return False
        interval = (self.watchdog_s or 0) / 2
        if not force and now - self._last_ping < interval:
            return False
        self._last_ping = now
        return self.notify("WATCHDOG=1")

    def idle(self) -> None:
        """The loop finished a cycle (or its work between cycles) and is waiting."""
        self._busy_since = None

    def busy(self) -> None:
        """The loop thread starts work other than a cycle (between cycles)."""
        self._busy_since = time.monotonic()

    def alive(self, stall_s: float) -> bool:
        """Whether the loop is waiting, or busy for less than `stall_s`."""
        since = self._busy_since
        return since is None or time.monotonic() - since < stall_s

    def start_liveness(self, stall_fraction: float = 0.75) -> bool:
        """Ping the watchdog from a thread every quarter interval while the loop is alive: a
        slow part on another thread never costs a ping, a loop stuck in one piece of work for
        `stall_fraction` of the interval is no longer pinged (and systemd kills it)."""
        if not self.address or not self.watchdog_s or self._pinger is not None:
            return False
        interval, stall_s = self.watchdog_s / 4, self.watchdog_s * stall_fraction

        def run() -> None:
            while not self._stop.wait(interval):
                if self.alive(stall_s):
                    self.notify("WATCHDOG=1")
                else:
                    log.error("loop busy for %.1f s: watchdog not pinged",
                              time.monotonic() - (self._busy_since or time.monotonic()))

        self._pinger = threading.Thread(target=run, name="watchdog", daemon=True)
        self._pinger.start()
        return True

    def stop_liveness(self) -> None:
        """Stop the watchdog thread."""
        self._stop.set()
        if self._pinger is not None:
            self._pinger.join(timeout=5)

    def stopping(self) -> bool:
        """Clean shutdown has begun."""
        return self.notify("STOPPING=1\nSTATUS=stopping")
