"""The CAN bus and canopen Network the box shares between its robots, and the box's heartbeat."""

from __future__ import annotations

import select
import socket
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import canopen
from can.interfaces.socketcand.socketcand import SocketCanDaemonBus

from appliance.execution.settings import CanopenSettings

EDS_DIR = Path(__file__).parent / "eds"
NMT_OPERATIONAL = 0x05


def eds_path(name: str) -> Path:
    """A shipped device description by model name (eds/NAME.eds or .dcf), or a path (a site's vendor file)."""
    for candidate in (EDS_DIR / f"{name}.eds", EDS_DIR / f"{name}.dcf"):
        if candidate.exists():
            return candidate
    return Path(name)


class BridgeBus(SocketCanDaemonBus):
    """python-can's socketcand client that reports a closed server instead of spinning on it."""

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        sock: socket.socket = self._SocketCanDaemonBus__socket  # type: ignore[attr-defined]
        if not self._SocketCanDaemonBus__message_buffer:  # type: ignore[attr-defined]
            ready, _, _ = select.select([sock], [], [], timeout)
            if not ready:
                return None, False
            try:
                peek = sock.recv(1, socket.MSG_PEEK)
            except OSError as exc:
                raise can.CanOperationError(f"socketcand connection failed: {exc}") from None
            if not peek:
                raise can.CanOperationError("socketcand server closed the connection")
        msg, filtered = super()._recv_internal(timeout)
        return msg, filtered


def open_bus(settings: CanopenSettings, timeout_s: float = 2.0) -> can.BusABC:
    """Open the configured bus (OSError / can.CanError when it cannot be opened)."""
    if settings.interface == "socketcand":
        # python-can retries a refused connection for 10 s; find out at once instead
        with socket.create_connection((settings.host, settings.port), timeout=timeout_s):
            pass
        return BridgeBus(channel=settings.channel, host=settings.host, port=settings.port,
                         tcp_tune=True)
    options: dict[str, Any] = {}
    if settings.interface not in ("virtual", "socketcan"):
        options["bitrate"] = settings.bitrate
    return can.Bus(interface=settings.interface, channel=settings.channel, **options)


@dataclass
class SharedNetwork:
    """One canopen Network per bus, used by every robot on it; the box heartbeat runs while used."""

    network: canopen.Network
    users: set[str] = field(default_factory=set)
    heartbeat: Any = None

    @property
    def failed(self) -> str:
        """Why the bus stopped receiving (server gone, adapter unplugged); empty while it works."""
        notifier = self.network.notifier
        exc = notifier.exception if notifier is not None else None
        return "" if exc is None else (str(exc) or type(exc).__name__)


_NETWORKS: dict[tuple[str, str, str, int], SharedNetwork] = {}
_LOCK = threading.Lock()


def _key(settings: CanopenSettings) -> tuple[str, str, str, int]:
    return (settings.interface, settings.channel, settings.host, settings.port)


def acquire(settings: CanopenSettings, user: str, timeout_s: float) -> SharedNetwork:
    """The shared network for this bus (opened now if needed), with the box heartbeat running."""
    with _LOCK:
        shared = _NETWORKS.get(_key(settings))
        if shared is None or shared.failed:
            bus = open_bus(settings, timeout_s)
            network = canopen.Network(bus)
            network.NOTIFIER_CYCLE = 0.05
            network.connect()
            shared = SharedNetwork(network)
            _NETWORKS[_key(settings)] = shared
        if shared.heartbeat is None:
            shared.heartbeat = shared.network.send_periodic(
                0x700 + settings.box_node_id, bytes([NMT_OPERATIONAL]), settings.heartbeat_ms / 1000)
        shared.users.add(user)
        return shared


def release(settings: CanopenSettings, user: str) -> None:
    """Stop using the network; the last user stops the box heartbeat and closes the bus."""
    with _LOCK:
        shared = _NETWORKS.get(_key(settings))
        if shared is None:
            return
        shared.users.discard(user)
        if shared.users:
            return
        del _NETWORKS[_key(settings)]
    if shared.heartbeat is not None:
        shared.heartbeat.stop()
    try:
        shared.network.disconnect()
    except (can.CanError, OSError, AttributeError):
        pass
