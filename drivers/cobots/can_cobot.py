"""A cobot reached over CAN with python-can (protocol in can_protocol.py); never blocks in poll."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can

from appliance.errors import ConfigError
from appliance.execution.driver import (
    CobotConnectionError,
    CobotDriver,
    CobotTimeoutError,
    Motion,
    MotionState,
    MotionStatus,
)
from appliance.execution.settings import CanSettings, ExecutionSettings
from appliance.planning.settings import RobotSettings
from drivers.cobots import can_protocol as p

_STATES = {
    p.RUNNING: MotionState.RUNNING,
    p.SUCCEEDED: MotionState.SUCCEEDED,
    p.FAILED: MotionState.FAILED,
    p.CANCELLED: MotionState.CANCELLED,
}


def open_bus(settings: CanSettings) -> can.BusABC:
    """Open the configured CAN bus (CobotConnectionError when it cannot be opened)."""
    options: dict[str, Any] = {}
    if settings.interface not in ("virtual", "socketcan"):
        options["bitrate"] = settings.bitrate
    try:
        return can.Bus(interface=settings.interface, channel=settings.channel, **options)
    except (can.CanError, OSError, ImportError, ValueError) as exc:
        raise CobotConnectionError(
            f"cannot open CAN bus {settings.interface}:{settings.channel}: {exc}"
        ) from None


class CanCobot(CobotDriver):
    """One CAN node: START/CANCEL commands out, STATUS frames in, drained on every poll."""

    def __init__(
        self,
        name: str,
        node_id: int,
        settings: CanSettings,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.name = name
        self.node_id = node_id
        self.settings = settings
        self.clock = clock
        self.bus: can.BusABC | None = None
        self.status: dict[int, MotionStatus] = {}
        self.sent_at: dict[int, float] = {}
        self.acked: set[int] = set()
        self.last_heartbeat: float | None = None
        self.heartbeat_state: int | None = None
        self.bad_frames = 0
        self._handle = 0

    @classmethod
    def from_settings(
        cls,
        robot: RobotSettings,
        settings: ExecutionSettings,
        clock: Callable[[], float] | None = None,
        seed: int = 0,
    ) -> CanCobot:
        """The CAN driver for a configured robot (its can_node_id is required)."""
        if robot.can_node_id is None:
            raise ConfigError(None, f"team.robots.{robot.name}.can_node_id is required for driver 'can'")
        return cls(robot.name, robot.can_node_id, settings.can)

    def connect(self, timeout_s: float | None = None) -> None:
        """Open the bus and wait for the node's heartbeat (reply to PING)."""
        timeout = timeout_s if timeout_s is not None else self.settings.connect_timeout_s
        if self.bus is None:
            self.bus = open_bus(self.settings)
        self._send(p.Command(p.PING, 0))
        deadline = time.monotonic() + timeout
        while self.last_heartbeat is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CobotTimeoutError(f"{self.name}: no heartbeat from CAN node {self.node_id}")
            self._drain(timeout=remaining)

    def close(self) -> None:
        """Shut the bus down."""
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    def start(self, motion: Motion) -> int:
        """Send START; the motion counts as running until the node says otherwise."""
        self._handle = self._handle % 255 + 1
        handle = self._handle
        x, y = motion.target_in
        self._send(p.Command(p.START, handle, motion.kind, x, y, len(motion.partners)))
        self.status[handle] = MotionStatus(MotionState.RUNNING)
        self.sent_at[handle] = self.clock()
        self.acked.discard(handle)
        return handle

    def poll(self, handle: int) -> MotionStatus:
        """Read every pending frame (no waiting) and report the motion's state."""
        self._drain(timeout=0.0)
        status = self.status.get(handle)
        if status is None:
            return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
        if (
            status.state is MotionState.RUNNING
            and handle not in self.acked
            and self.clock() - self.sent_at[handle] > self.settings.reply_timeout_s
        ):
            status = MotionStatus(MotionState.FAILED, f"no acknowledgement from node {self.node_id}")
            self.status[handle] = status
        return status

    def cancel(self, handle: int) -> None:
        """Send CANCEL (the node confirms with a STATUS frame)."""
        if handle in self.status and self.status[handle].state is MotionState.RUNNING:
            self._send(p.Command(p.CANCEL, handle))

    def wait(self, handle: int, timeout_s: float) -> MotionStatus:
        """Block until the motion leaves RUNNING or the timeout passes (for scripts, not trees)."""
        deadline = time.monotonic() + timeout_s
        status = self.poll(handle)
        while status.state is MotionState.RUNNING:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CobotTimeoutError(f"{self.name}: motion {handle} still running")
            self._drain(timeout=remaining, until=handle)
            status = self.poll(handle)
        return status

    def health(self) -> dict[str, Any]:
        """Bus open, heartbeat state and how many frames could not be read."""
        return {
            "name": self.name,
            "driver": "can",
            "node_id": self.node_id,
            "ok": self.bus is not None and self.heartbeat_state in (0, 1),
            "heartbeat_state": self.heartbeat_state,
            "bad_frames": self.bad_frames,
        }

    def _send(self, cmd: p.Command) -> None:
        if self.bus is None:
            raise CobotConnectionError(f"{self.name}: not connected")
        msg = can.Message(
            arbitration_id=p.COMMAND_BASE + self.node_id,
            data=p.encode_command(cmd),
            is_extended_id=False,
        )
        try:
            self.bus.send(msg, timeout=self.settings.reply_timeout_s)
        except can.CanError as exc:
            raise CobotConnectionError(f"{self.name}: CAN send failed: {exc}") from None

    def _drain(self, timeout: float, until: int | None = None) -> None:
        """Read frames: all pending ones, waiting up to `timeout` for the first."""
        assert self.bus is not None
        wait = timeout
        while True:
            msg = self.bus.recv(timeout=wait)
            if msg is None:
                return
            wait = 0.0
            if msg.arbitration_id != p.STATUS_BASE + self.node_id:
                continue
            try:
                st = p.decode_status(msg.data)
            except ValueError:
                self.bad_frames += 1
                continue
            if st.opcode == p.HEARTBEAT:
                self.last_heartbeat = self.clock()
                self.heartbeat_state = st.state
                continue
            self._on_status(st)
            if until is not None and st.handle == until and st.state != p.RUNNING:
                return

    def _on_status(self, st: p.Status) -> None:
        if st.handle not in self.status:
            return
        self.acked.add(st.handle)
        if st.state == p.UNKNOWN:
            self.status[st.handle] = MotionStatus(MotionState.FAILED, "node does not know the motion")
            return
        state = _STATES.get(st.state, MotionState.FAILED)
        reason = p.ERROR_TEXT.get(st.error, f"error {st.error}") if state is MotionState.FAILED else ""
        self.status[st.handle] = MotionStatus(state, reason)
