"""systemd notification (Type=notify): READY, STATUS, WATCHDOG, STOPPING.

Uses systemd-python's `daemon.notify` when installed; otherwise writes the datagram itself.
Without $NOTIFY_SOCKET (not started by systemd) every call is a plain no-op.
"""

from __future__ import annotations

import logging
import os
import socket
import time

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
        self.sent: list[str] = []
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
        """Ping the watchdog (at most every half interval) — call it from the loop only."""
        now = time.monotonic()
        interval = (self.watchdog_s or 0) / 2
        if not force and now - self._last_ping < interval:
            return False
        self._last_ping = now
        return self.notify("WATCHDOG=1")

    def stopping(self) -> bool:
        """Clean shutdown has begun."""
        return self.notify("STOPPING=1\nSTATUS=stopping")
