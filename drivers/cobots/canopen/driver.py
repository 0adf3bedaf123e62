"""A CAN arm as a CiA 402 device, through the `canopen` package; never blocks in poll.

At connect: NMT pre-operational, SDO identity and configuration (heartbeat producer 1017h,
consumer of the box's heartbeat 1016h, profile position mode 6060h), the PDO mapping
(RPDO1 controlword, set-point id, gripper, approach and retreat; RPDO2-4 the Cartesian
target; TPDO1 statusword, accepted/completed set-point, gripper, mode), NMT start,
CiA 402 shutdown / switch on / enable operation. A motion is a profile-position set-point
(controlword bit 4, acknowledged by statusword bit 12, finished by bit 10 with the
completed set-point id). EMCY frames become typed errors; a node silent for two of its
heartbeat periods is LOST.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import canopen
from canopen.profiles.p402 import BaseNode402
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from appliance.errors import ConfigError
from appliance.execution.driver import (
    CobotCommandError,
    CobotConnectionError,
    CobotDriver,
    CobotEmergencyStopError,
    CobotError,
    CobotFaultError,
    CobotLinkFaultError,
    CobotLostError,
    CobotProtectiveStopError,
    CobotTimeoutError,
    Motion,
    MotionState,
    MotionStatus,
    RobotMode,
    RobotStatus,
)
from appliance.execution.settings import ActionDurations, CanopenSettings, ExecutionSettings
from appliance.planning.settings import RobotSettings
from drivers.cobots.canopen import network as shared_network
from drivers.cobots.canopen.twin import (
    EMCY_ESTOP,
    EMCY_HEARTBEAT,
    EMCY_PROTECTIVE,
    ESTOP,
    FAULT,
    GRIP_HOLDING,
    OE,
    PROTECTIVE,
    QSA,
    SETPOINT_ACK,
    STATE_NAMES,
    TARGET_REACHED,
)

# the mode (6060h) is written once by SDO at connect; it needs no PDO, so no warning about it
logging.getLogger("canopen.profiles.p402").setLevel(logging.ERROR)

CIA402 = 0x0192
CW_ENABLE, CW_NEW_SETPOINT, CW_HALT, CW_QUICK_STOP = 0x000F, 0x0010, 0x0100, 0x0002
CW_FAULT_RESET = 0x0080
GRIP_CODES = {"keep": 0, "close": 1, "open": 2}
STATE_MASK = 0x6F


@dataclass
class _Motion:
    motion: Motion
    ident: int
    sent: float
    timeout_s: float
    acked: float | None = None
    state: MotionState = MotionState.RUNNING
    error: CobotError | None = None


class CanopenCobot(CobotDriver):
    """One CiA 402 node on a shared canopen Network."""

    def __init__(
        self,
        name: str,
        node_id: int,
        settings: CanopenSettings,
        durations: ActionDurations | None = None,
        timeout_factor: float = 3.0,
    ) -> None:
        self.name = name
        self.node_id = node_id
        self.settings = settings
        self.durations = durations or ActionDurations()
        self.timeout_factor = timeout_factor
        self.node: BaseNode402 | None = None
        self.shared: shared_network.SharedNetwork | None = None
        self.lock = threading.RLock()
        self.motions: dict[int, _Motion] = {}
        self.last_heartbeat: float | None = None
        self.nmt_state: int | None = None
        self.emcy: CobotError | None = None
        self.identity: dict[str, Any] = {}
        self._next = 0
        self._sent_cw: int | None = None  # the controlword last sent by RPDO (None: unknown)
        self._closed = True

    @classmethod
    def from_settings(
        cls,
        robot: RobotSettings,
        settings: ExecutionSettings,
        clock: Callable[[], float] | None = None,
        seed: int = 0,
    ) -> CanopenCobot:
        """The CANopen driver for a configured robot (its can_node_id is required)."""
        node_id = node_id_of(robot, settings.canopen)
        if settings.canopen.twins:
            from drivers.cobots.canopen.twins import ensure_twin

            reach = settings.cell(robot.name).reach_m
            if reach is None and robot.reach_in is not None:
                reach = robot.reach_in * 0.0254
            ensure_twin(settings.canopen, node_id, reach_m=reach or 0.0)
        return cls(robot.name, node_id, settings.canopen, settings.durations_s,
                   settings.liveness.motion_timeout_factor)

    # -- connect / close -------------------------------------------------------------------------
    def connect(self, timeout_s: float = 2.0) -> None:
        """NMT, SDO configuration, PDO mapping, NMT start, CiA 402 enable operation."""
        timeout_s = max(timeout_s, self.settings.connect_timeout_s)
        self.close()
        eds = shared_network.eds_path(self.settings.eds)
        if not eds.exists():
            raise CobotConnectionError(self.name, f"no device description {eds}")
        try:
            self.shared = shared_network.acquire(self.settings, self.name, timeout_s)
        except (OSError, can.CanError, ValueError, ImportError) as exc:
            raise CobotConnectionError(
                self.name, f"cannot open CAN bus {self.settings.interface}:{self.settings.channel}: {exc}"
            ) from None
        self._closed = False
        node = BaseNode402(self.node_id, str(eds))
        node.sdo.RESPONSE_TIMEOUT = self.settings.sdo_timeout_s
        # canopen's state-machine waits are upper bounds; a loaded box needs more than its defaults
        node.TIMEOUT_SWITCH_STATE_FINAL = max(timeout_s, 0.8)
        node.TIMEOUT_SWITCH_STATE_SINGLE = node.TIMEOUT_RESET_FAULT = 1.0
        node.TIMEOUT_CHECK_TPDO = 1.0
        self.shared.network.add_node(node)
        self.node = node
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)
        try:
            self._configure(node, timeout_s)
        except SdoCommunicationError as exc:
            self.close()
            raise CobotTimeoutError(self.name, f"node {self.node_id} does not answer SDO: {exc}",
                                    "connect", timeout_s) from None
        except SdoAbortedError as exc:
            self.close()
            raise CobotCommandError(self.name, f"node {self.node_id} refused configuration: {exc}") from None
        except RuntimeError as exc:
            self.close()
            raise CobotTimeoutError(self.name, f"CiA 402 enable failed: {exc}", "connect", timeout_s) from None

    def _configure(self, node: BaseNode402, timeout_s: float) -> None:
        hb = self.settings.heartbeat_ms
        deadline = time.monotonic() + timeout_s
        while True:  # a node still booting answers a little later
            node.nmt.state = "PRE-OPERATIONAL"
            try:
                device_type = node.sdo[0x1000].raw
                break
            except SdoCommunicationError:
                if time.monotonic() > deadline:
                    raise
        if device_type & 0xFFFF != CIA402:
            raise SdoAbortedError(0x06090030)  # value range: not a CiA 402 device
        self.identity = {
            "device": node.sdo[0x1008].raw, "firmware": node.sdo[0x100A].raw,
            "vendor_id": node.sdo[0x1018][1].raw, "product": node.sdo[0x1018][2].raw,
            "revision": node.sdo[0x1018][3].raw, "serial": node.sdo[0x1018][4].raw,
        }
        node.sdo[0x1017].raw = hb
        node.sdo[0x1016][1].raw = (self.settings.box_node_id << 16) | self.settings.box_timeout_ms
        node.sdo[0x6060].raw = 1  # profile position
        self._map_pdos(node)
        node.setup_402_state_machine(read_pdos=False)
        sync = self.shared.network.sync  # type: ignore[union-attr]
        if self.settings.sync_period_ms and getattr(sync, "_task", None) is None:  # one producer
            sync.start(self.settings.sync_period_ms / 1000)
        node.nmt.state = "OPERATIONAL"
        node.nmt.wait_for_heartbeat(timeout_s)
        node.tpdo_values[0x6041] = node.sdo[0x6041].raw
        if node.is_faulted():
            node.reset_from_fault()
        node.state = "OPERATION ENABLED"
        self._sent_cw = None

    def _map_pdos(self, node: BaseNode402) -> None:
        """RPDO1 control, RPDO2-4 the target pose, TPDO1 the status (cleared and written by SDO)."""
        rows: list[tuple[Any, int, list[tuple[int, int]]]] = [
            (node.rpdo[1], 0x200, [(0x2103, 0), (0x2102, 0), (0x2101, 0), (0x2104, 0), (0x6040, 0)]),
            (node.rpdo[2], 0x300, [(0x2100, 1), (0x2100, 2)]),
            (node.rpdo[3], 0x400, [(0x2100, 3), (0x2100, 4)]),
            (node.rpdo[4], 0x500, [(0x2100, 5), (0x2100, 6)]),
            (node.tpdo[1], 0x180, [(0x6041, 0), (0x2110, 0), (0x2111, 0), (0x2112, 0), (0x6061, 0)]),
        ]
        synced = bool(self.settings.sync_period_ms)
        for pdo, base, entries in rows:
            pdo.clear()
            for index, sub in entries:
                pdo.add_variable(index, sub)
            pdo.cob_id = base + self.node_id
            pdo.trans_type = 1 if synced and base == 0x180 else 255
            if base == 0x180:  # status at least every event timer, on change at once
                pdo.event_timer = min(self.settings.heartbeat_ms, 100)
            pdo.enabled = True
            pdo.save()

    def close(self) -> None:
        """Halt, quick stop and NMT stop the node, then leave the bus (the last robot closes it)."""
        with self.lock:
            node, self.node = self.node, None
            for run in self.motions.values():
                if run.state is MotionState.RUNNING:
                    run.state = MotionState.CANCELLED
            if node is not None:
                try:
                    self._control(node, CW_ENABLE | CW_HALT)
                    self._control(node, CW_QUICK_STOP)
                    node.nmt.state = "STOPPED"
                except (can.CanError, OSError, RuntimeError):
                    pass
                node.remove_network()
            if not self._closed:
                self._closed = True
                shared_network.release(self.settings, self.name)
            self.shared = None
            self.last_heartbeat = None

    # -- callbacks (notifier thread) -------------------------------------------------------------
    def _on_heartbeat(self, state: int) -> None:
        self.last_heartbeat = time.monotonic()
        self.nmt_state = state

    def _on_emcy(self, entry: canopen.emcy.EmcyError) -> None:
        with self.lock:
            self.emcy = None if entry.code & 0xFF00 == 0 else _typed(self.name, entry)

    # -- motions -----------------------------------------------------------------------------------
    def start(self, motion: Motion) -> int:
        """Write the target (RPDO2-4), then a new set-point edge (RPDO1); returns at once."""
        with self.lock:
            status = self.status()
            node = self.node
            if not status.available or node is None:
                raise status.error or CobotCommandError(self.name, f"not ready ({status.mode.value})")
            self._next += 1
            ident = (self._next - 1) % 0xFF + 1  # set-point ids 1..255 (2103h is 8 bits)
            values = [round(v * 1e6) for v in motion.target.as_list()]
            for pdo, pair in zip((node.rpdo[2], node.rpdo[3], node.rpdo[4]), (values[0:2], values[2:4], values[4:6]), strict=True):
                pdo[0].raw, pdo[1].raw = pair
            control = node.rpdo[1]
            control[0].raw = ident
            control[1].raw = GRIP_CODES[motion.grip]
            control[2].raw = round(motion.approach_m * 1000)
            control[3].raw = round(float(motion.retreat_m or 0.0) * 1000)
            try:
                if self._sent_cw is None or self._sent_cw & CW_NEW_SETPOINT:
                    self._control(node, CW_ENABLE)  # falling edge of bit 4 first (the ack's
                    # hand-shake cleared it already, unless the last set-point went unanswered)
                for pdo in (node.rpdo[2], node.rpdo[3], node.rpdo[4]):
                    pdo.transmit()
                self._control(node, CW_ENABLE | CW_NEW_SETPOINT)
            except (can.CanError, OSError, RuntimeError) as exc:
                raise CobotLostError(self.name, f"cannot send the set-point: {exc}", 0.0) from None
            timeout = motion.timeout_s or self.durations.of(motion.kind) * self.timeout_factor
            self.motions[self._next] = _Motion(motion, ident, time.monotonic(), timeout)
            return self._next

    def poll(self, handle: int) -> MotionStatus:
        """Acknowledged? finished with this set-point's id? stopped? timed out? (never blocks)."""
        with self.lock:
            run = self.motions.get(handle)
            if run is None:
                return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
            if run.state is MotionState.RUNNING:
                self._advance(run)
            return MotionStatus(run.state, run.error.message if run.error else "", run.error)

    def _advance(self, run: _Motion) -> None:
        node = self.node
        status = self.status()
        if node is None or not status.available:
            run.state, run.error = MotionState.FAILED, status.error
            return
        now = time.monotonic()
        sw = node.tpdo_values.get(0x6041, 0)
        if run.acked is None:
            if node.tpdo_values.get(0x2110) == run.ident and sw & SETPOINT_ACK:
                run.acked = now
                self._control(node, CW_ENABLE)  # hand-shake: clear bit 4
            elif now - run.sent > self.settings.sdo_timeout_s * 4:
                self._fail(run, CobotTimeoutError(self.name, f"set-point {run.ident} not acknowledged",
                                                  "ack", self.settings.sdo_timeout_s * 4))
                return
        if node.tpdo_values.get(0x2111) == run.ident and sw & TARGET_REACHED:
            run.state = MotionState.SUCCEEDED
        elif run.acked is not None and now - run.acked > run.timeout_s:
            self._fail(run, CobotTimeoutError(
                self.name, f"{run.motion.kind} not finished {run.timeout_s:g} s after acknowledgement",
                "motion", run.timeout_s))

    def _fail(self, run: _Motion, error: CobotError) -> None:
        run.state, run.error = MotionState.FAILED, error
        self.halt()

    def cancel(self, handle: int) -> None:
        """Halt (controlword bit 8) if this motion is the one running."""
        with self.lock:
            run = self.motions.get(handle)
            if run is None or run.state is not MotionState.RUNNING:
                return
            self._advance(run)
            if run.state is MotionState.RUNNING:
                run.state = MotionState.CANCELLED
                self.halt()

    def halt(self) -> None:
        """Halt bit: the arm stops and stays in operation enabled."""
        with self.lock:
            for run in self.motions.values():
                if run.state is MotionState.RUNNING:
                    run.state = MotionState.CANCELLED
            if self.node is not None:
                try:
                    self._control(self.node, CW_ENABLE | CW_HALT)
                except (can.CanError, OSError, RuntimeError):
                    pass

    def _control(self, node: BaseNode402, word: int) -> None:
        node.rpdo[1][4].raw = word
        node.rpdo[1].transmit()
        self._sent_cw = word

    # -- liveness ------------------------------------------------------------------------------------
    def status(self) -> RobotStatus:
        """From the heartbeat age, the bus, the statusword and the last EMCY (never blocks)."""
        node = self.node
        if node is None or self.shared is None:
            return RobotStatus(RobotMode.DISCONNECTED)
        holding = "member" if node.tpdo_values.get(0x2112) == GRIP_HOLDING else None
        holding = self._held() if holding else None
        silent = time.monotonic() - self.last_heartbeat if self.last_heartbeat else 0.0
        limit = 2 * self.settings.heartbeat_ms / 1000
        if self.shared.failed:
            return RobotStatus(RobotMode.LOST, CobotLostError(self.name, f"CAN bus down: {self.shared.failed}",
                                                              silent), holding, silent)
        if silent > limit:
            return RobotStatus(RobotMode.LOST, CobotLostError(
                self.name, f"node {self.node_id} heartbeat missed for {silent:.2f} s", silent), holding, silent)
        sw = node.tpdo_values.get(0x6041, 0)
        state = sw & STATE_MASK if sw & STATE_MASK in (OE, QSA) else sw & 0x4F
        if sw & ESTOP:
            return RobotStatus(RobotMode.EMERGENCY_STOP, self.emcy if isinstance(
                self.emcy, CobotEmergencyStopError) else CobotEmergencyStopError(self.name, "emergency stop"),
                holding, silent)
        if state == QSA and sw & PROTECTIVE:
            return RobotStatus(RobotMode.PROTECTIVE_STOP, self.emcy if isinstance(
                self.emcy, CobotProtectiveStopError) else CobotProtectiveStopError(self.name, "protective stop"),
                holding, silent)
        if state == FAULT:
            return RobotStatus(RobotMode.FAULT, self.emcy or CobotFaultError(self.name, "drive fault"),
                               holding, silent)
        if state != OE:
            why = STATE_NAMES.get(state, f"statusword {sw:#06x}")
            return RobotStatus(RobotMode.FAULT, CobotFaultError(self.name, f"not enabled ({why})"), holding, silent)
        return RobotStatus(RobotMode.READY, None, holding, silent)

    def _held(self) -> str:
        picks = [r.motion.component_id for r in self.motions.values()
                 if r.state is MotionState.SUCCEEDED and r.motion.grip == "close"]
        return picks[-1] if picks else "member"

    def reset(self) -> None:
        """Fault reset / leave quick stop and re-enable (blocks up to a second)."""
        status = self.status()
        if status.available:
            return
        node = self.node
        if node is None or status.mode in (RobotMode.LOST, RobotMode.DISCONNECTED, RobotMode.EMERGENCY_STOP):
            raise status.error or CobotConnectionError(self.name, "not connected")
        try:
            if status.mode is RobotMode.PROTECTIVE_STOP:  # unlatch: fault-reset edge, then enable
                self._control(node, CW_ENABLE | CW_FAULT_RESET)
                self._control(node, CW_ENABLE)
            node.tpdo_values[0x6041] = node.sdo[0x6041].raw
            if node.is_faulted():
                node.reset_from_fault()
            node.state = "OPERATION ENABLED"
            self._sent_cw = None
        except (SdoCommunicationError, RuntimeError) as exc:
            raise CobotTimeoutError(self.name, f"reset failed: {exc}", "connect", 1.0) from None
        self.emcy = None

    def info(self) -> dict[str, Any]:
        """Identity read at connect (1008h, 100Ah, 1018h)."""
        return {"driver": "canopen", "node_id": self.node_id, **self.identity}

    def health(self) -> dict[str, Any]:
        """Health plus driver and node id."""
        out = super().health()
        out.update(driver="canopen", node_id=self.node_id)
        return out


def node_id_of(robot: RobotSettings, settings: CanopenSettings) -> int:
    """The robot's node id: `can_node_id`, else the number its name ends with (cobot_2 -> 2)."""
    node_id = robot.can_node_id
    if node_id is None:
        digits = re.search(r"(\d+)$", robot.name)
        node_id = int(digits.group(1)) if digits else None
    if node_id is None or not 1 <= node_id <= 126 or node_id == settings.box_node_id:
        raise ConfigError(None, f"team.robots.{robot.name}.can_node_id: set a node id 1..126 "
                          "(other than the box's) for driver 'canopen'")
    return node_id


def _typed(robot: str, entry: canopen.emcy.EmcyError) -> CobotError:
    """An EMCY frame as the error the executor acts on."""
    text = entry.data.rstrip(b"\0").decode("ascii", "replace")
    detail = f"EMCY {entry.code:#06x} {entry.get_desc() or 'device specific'}" + (f" ({text})" if text else "")
    if entry.code == EMCY_PROTECTIVE:
        return CobotProtectiveStopError(robot, detail)
    if entry.code == EMCY_ESTOP:
        return CobotEmergencyStopError(robot, detail)
    if entry.code == EMCY_HEARTBEAT:
        return CobotLinkFaultError(robot, f"{detail}: the robot lost the box's heartbeat", entry.code,
                                   entry.register)
    return CobotFaultError(robot, detail, entry.code, entry.register)
