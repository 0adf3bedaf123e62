"""A virtual cobot node that answers the CAN protocol on a bus (python-can's virtual bus in tests)."""

from __future__ import annotations

import threading
from collections.abc import Callable

import can

from appliance.execution.driver import Motion, MotionState
from appliance.execution.settings import ActionDurations, CanSettings
from appliance.execution.virtual import VirtualCobot
from drivers.cobots import can_protocol as p
from drivers.cobots.can_cobot import open_bus

_CODES = {
    MotionState.RUNNING: p.RUNNING,
    MotionState.SUCCEEDED: p.SUCCEEDED,
    MotionState.FAILED: p.FAILED,
    MotionState.CANCELLED: p.CANCELLED,
}


class VirtualCobotNode:
    """Runs motions on a VirtualCobot and reports them as CAN status frames."""

    def __init__(
        self,
        node_id: int,
        settings: CanSettings,
        durations: ActionDurations | None = None,
        clock: Callable[[], float] | None = None,
        failure_rate: float = 0.0,
    ) -> None:
        self.node_id = node_id
        self.engine = VirtualCobot(f"node_{node_id}", durations, clock, failure_rate)
        self.engine.connect()
        self.bus = open_bus(settings)
        self.motions: dict[int, int] = {}  # appliance handle -> engine handle
        self.reported: set[int] = set()
        self.fault = False
        self.silent = False
        self.received: list[p.Command] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def process(self, timeout: float = 0.0) -> int:
        """Answer every pending command, then report motions that ended; returns frames read."""
        count = 0
        wait = timeout
        while True:
            msg = self.bus.recv(timeout=wait)
            if msg is None:
                break
            wait = 0.0
            if msg.arbitration_id != p.COMMAND_BASE + self.node_id:
                continue
            count += 1
            self._on_frame(msg.data)
        self._report_finished()
        return count

    def _on_frame(self, data: bytes | bytearray) -> None:
        try:
            cmd = p.decode_command(data)
        except ValueError:
            self._reply(p.STATUS, data[1] if len(data) > 1 else 0, p.FAILED, p.ERROR_REJECTED)
            return
        self.received.append(cmd)
        if self.silent:
            return
        if cmd.opcode == p.PING:
            self._reply(p.HEARTBEAT, 0, 2 if self.fault else (1 if self._busy() else 0))
        elif cmd.opcode == p.START:
            if self.fault:
                self._reply(p.STATUS, cmd.handle, p.FAILED, p.ERROR_FAULT)
                return
            assert cmd.kind is not None
            motion = Motion(cmd.kind, f"can:{cmd.handle}", (cmd.x_in, cmd.y_in))
            self.motions[cmd.handle] = self.engine.start(motion)
            self.reported.discard(cmd.handle)
            self._reply(p.STATUS, cmd.handle, p.RUNNING)
        elif cmd.opcode == p.CANCEL:
            if cmd.handle in self.motions:
                self.engine.cancel(self.motions[cmd.handle])
            self._status(cmd.handle)
        elif cmd.opcode == p.QUERY:
            self._status(cmd.handle)

    def _status(self, handle: int) -> None:
        if handle not in self.motions:
            self._reply(p.STATUS, handle, p.UNKNOWN, p.ERROR_REJECTED)
            return
        state = self.engine.poll(self.motions[handle]).state
        error = p.ERROR_MOTION if state is MotionState.FAILED else p.ERROR_NONE
        self._reply(p.STATUS, handle, _CODES[state], error)
        if state is not MotionState.RUNNING:
            self.reported.add(handle)

    def _report_finished(self) -> None:
        if self.silent:
            return
        for handle, engine_handle in self.motions.items():
            if handle in self.reported:
                continue
            if self.engine.poll(engine_handle).state is not MotionState.RUNNING:
                self._status(handle)

    def _busy(self) -> bool:
        return any(
            self.engine.poll(h).state is MotionState.RUNNING for h in self.motions.values()
        )

    def _reply(self, opcode: int, handle: int, state: int, error: int = p.ERROR_NONE) -> None:
        data = p.encode_status(p.Status(opcode, handle, state, error))
        msg = can.Message(arbitration_id=p.STATUS_BASE + self.node_id, data=data, is_extended_id=False)
        self.bus.send(msg)

    def start(self) -> None:
        """Serve the bus from a background thread until stop()."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name=f"can-node-{self.node_id}", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            self.process(timeout=0.005)

    def stop_serving(self) -> None:
        """Stop the background thread; the bus stays open for process()."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def stop(self) -> None:
        """Stop serving and close the bus."""
        self.stop_serving()
        self.bus.shutdown()

    def __enter__(self) -> VirtualCobotNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
