"""A CiA 402 slave-node twin of a CAN arm: canopen's LocalNode with the shipped EDS.

It answers like the device the EDS describes: NMT, SDO, the PDO mapping the master writes
(applied on NMT start), the CiA 402 state machine, profile-position set-point handshake
with Cartesian targets (2100h-2103h), heartbeat producer (1017h) and consumer of the box's
heartbeat (1016h: lost -> quick stop, FAULT, EMCY 8130h), EMCY on every fault.
Travel time: path length (approach, down, up by the retreat) / speed, plus the gripper.
Run one per process: `python -m drivers.cobots.canopen.twin --node-id 1 --port 29536`.
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import canopen

# statusword state bits (CiA 402) and the bits this device adds
SOD, RTSO, SO, OE, QSA, FAULT = 0x0040, 0x0021, 0x0023, 0x0027, 0x0007, 0x0008
REMOTE, TARGET_REACHED, SETPOINT_ACK = 0x0200, 0x0400, 0x1000
PROTECTIVE, ESTOP = 0x4000, 0x8000
EMCY_HEARTBEAT, EMCY_PROTECTIVE, EMCY_ESTOP, EMCY_REACH, EMCY_DRIVE = 0x8130, 0xFF10, 0xFF20, 0x8612, 0x5530
GRIP_OPEN, GRIP_CLOSED, GRIP_HOLDING = 0, 1, 2
STATE_NAMES = {SOD: "switch_on_disabled", RTSO: "ready_to_switch_on", SO: "switched_on",
               OE: "operation_enabled", QSA: "quick_stop_active", FAULT: "fault"}


class ArmTwin:
    """One simulated CiA 402 arm on a canopen Network; its motion runs in a background thread."""

    def __init__(
        self,
        node_id: int,
        eds: str | Path,
        network: canopen.Network,
        speed_mps: float = 0.5,
        grip_s: float = 0.2,
        box_node_id: int = 127,
        events: str | Path | None = None,
        reach_m: float | None = None,
    ) -> None:
        self.node = canopen.LocalNode(node_id, str(eds))
        if reach_m is not None:  # 0 = no limit (an arm on a track along the table)
            self.node.set_data(0x2120, 0, struct.pack("<I", round(reach_m * 1000)))
        self.network = network
        self.speed = speed_mps
        self.grip_s = grip_s
        self.box_node_id = box_node_id
        self.events_path = Path(events) if events else None
        self.lock = threading.RLock()
        self.state = SOD
        self.flags = 0
        self.controlword = 0
        self.accepted = 0
        self.completed = 0
        self.gripper = GRIP_OPEN
        self.error_code = 0
        self.pose = [0.4, 0.0, 0.5, math.pi, 0.0, 0.0]
        self.target: list[float] | None = None
        self.motion: dict[str, Any] | None = None
        self.box_seen: float | None = None
        self.silent = False
        self.events: list[dict[str, Any]] = []
        self._stop = threading.Event()
        self._last_tpdo: tuple[int, ...] | None = None
        self._sent_at = 0.0
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        network.add_node(self.node)
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x700 + box_node_id, self._on_box_heartbeat)
        network.subscribe(0x80, self._on_sync)
        for rpdo in self.node.rpdo.values():
            rpdo.add_callback(self._on_rpdo)
        self.node.nmt.send_command(0x80)  # boot-up: INITIALISING -> PRE-OPERATIONAL
        self._thread = threading.Thread(target=self._run, name=f"twin-{node_id}", daemon=True)
        self._thread.start()

    # -- what the test harness sees and does -------------------------------------------------
    @property
    def moving(self) -> bool:
        """Whether a motion is executing."""
        return self.motion is not None

    @property
    def statusword(self) -> int:
        """The CiA 402 statusword as the master reads it."""
        return self.state | self.flags | REMOTE

    def inject(self, kind: str) -> None:
        """Fail as a real arm does: fault, protective_stop, emergency_stop, or lost (goes silent)."""
        with self.lock:
            if kind == "lost":
                self.silent = True
                self.node.nmt.stop_heartbeat()
                self._event("silent", "stopped answering (simulated cable cut)")
            elif kind == "fault":
                self._fault(EMCY_DRIVE, "drive hardware fault (simulated)")
            elif kind == "protective_stop":
                self._halt_motion("protective stop")
                self.state, self.flags = QSA, self.flags | PROTECTIVE
                self._emcy(EMCY_PROTECTIVE, "protective stop")
            elif kind == "emergency_stop":
                self._halt_motion("emergency stop")
                self.state, self.flags = SOD, self.flags | ESTOP
                self._emcy(EMCY_ESTOP, "emergency stop")
            else:
                raise ValueError(f"unknown fault {kind!r}")
            self._send_status()

    def close(self) -> None:
        """Stop the twin's thread and heartbeat and leave the network."""
        self._stop.set()
        self._thread.join(timeout=1)
        self.node.nmt.stop_heartbeat()
        self.network.unsubscribe(0, self._on_nmt)
        self.network.unsubscribe(0x700 + self.box_node_id, self._on_box_heartbeat)
        self.network.unsubscribe(0x80, self._on_sync)
        self.node.remove_network()

    # -- the bus side ---------------------------------------------------------------------------
    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        values = {0x6041: self.statusword, 0x6061: 1 if self.state == OE else 0,
                  0x603F: self.error_code, 0x1001: 1 if self.state == FAULT else 0,
                  0x2110: self.accepted, 0x2111: self.completed, 0x2112: self.gripper}
        return values.get(index)

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        if index == 0x6040 and not self.silent:
            with self.lock:
                self._control(struct.unpack("<H", data)[0])

    def _on_rpdo(self, pdo: Any) -> None:
        if self.silent:
            return
        entries = [(v.index, v.subindex, v.get_data()) for v in pdo]
        entries.sort(key=lambda e: e[0] == 0x6040)  # the controlword acts on the rest
        for index, subindex, data in entries:
            self.node.set_data(index, subindex, data)

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silent or len(data) < 2 or data[1] not in (0, self.node.id):
            return
        if data[0] == 0x01:  # start: apply the PDO mapping the master configured
            self.node.rpdo.read()
            self.node.tpdo.read()
            self._last_tpdo = None
            self._send_status()
        elif data[0] in (0x02, 0x80, 0x81, 0x82):
            with self.lock:
                if self.motion is not None:
                    self._halt_motion(f"NMT {data[0]:#04x}")
                if self.state in (OE, QSA):
                    self.state = SOD

    def _on_box_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not self.silent:
            self.box_seen = time.monotonic()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        pdo = self.node.tpdo[1]
        if not self.silent and pdo.enabled and pdo.trans_type is not None and 1 <= pdo.trans_type <= 240:
            self._send_status(force=True)

    def _unsigned(self, index: int, subindex: int = 0) -> int:
        return int.from_bytes(self.node.get_data(index, subindex), "little")

    def _nmt_operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"

    # -- CiA 402 state machine -------------------------------------------------------------------
    def _control(self, cw: int) -> None:
        prev, self.controlword = self.controlword, cw
        reset_edge = bool(cw & 0x80 and not prev & 0x80)
        if self.state == FAULT or self.flags & PROTECTIVE:  # latched until a fault-reset edge
            if reset_edge and self.state == FAULT:
                self.state, self.error_code = SOD, 0
                self.flags &= ~(PROTECTIVE | ESTOP)
            elif reset_edge:
                self.flags &= ~PROTECTIVE
            if reset_edge:
                self.node.emcy.reset()
                self._event("fault_reset", "fault reset")
            self._send_status()
            return
        if self.flags & ESTOP:
            self._send_status()
            return
        command = cw & 0x0F
        if not cw & 0x02:  # disable voltage
            self._leave_enabled("disable voltage", SOD)
        elif not cw & 0x04:  # quick stop
            self._leave_enabled("quick stop", QSA if self.state == OE else SOD)
        elif command == 0x06:  # shutdown
            self._leave_enabled("shutdown", RTSO)
        elif command == 0x07:  # switch on
            if self.state in (RTSO, OE):
                self._leave_enabled("switch on", SO)
        elif command == 0x0F:  # enable operation
            if self.state in (SO, RTSO, QSA):
                self.state = OE
            if self.state == OE:
                self._profile_position(cw, prev)
        self._send_status()

    def _leave_enabled(self, why: str, state: int) -> None:
        if self.motion is not None:
            self._halt_motion(why)
        if not (state == QSA and self.state != OE):
            self.state = state

    def _profile_position(self, cw: int, prev: int) -> None:
        if cw & 0x100:  # halt
            if self.motion is not None:
                self._halt_motion("halt")
            self.flags |= TARGET_REACHED
            return
        if cw & 0x10 and not prev & 0x10:
            self._accept_setpoint()
        elif not cw & 0x10:
            self.flags &= ~SETPOINT_ACK

    def _accept_setpoint(self) -> None:
        data = self.node.data_store
        raw = [struct.unpack("<i", data.get(0x2100, {}).get(s, b"\0\0\0\0"))[0] for s in range(1, 7)]
        target = [v / 1e6 for v in raw]
        approach = struct.unpack("<H", data.get(0x2101, {}).get(0, b"\0\0"))[0] / 1000
        retreat = struct.unpack("<H", data.get(0x2104, {}).get(0, b"\0\0"))[0] / 1000
        grip = data.get(0x2102, {}).get(0, b"\0")[0]
        ident = data.get(0x2103, {}).get(0, b"\0")[0]
        reach = self._unsigned(0x2120) / 1000
        self.accepted = ident
        self.flags = (self.flags | SETPOINT_ACK) & ~TARGET_REACHED
        if reach and math.dist(target[:3], (0.0, 0.0, 0.0)) > reach:
            self._fault(EMCY_REACH, f"set-point {ident} out of reach")
            return
        travel = math.dist(self.pose[:3], [target[0], target[1], target[2] + approach]) + approach + retreat
        duration = travel / self.speed + (self.grip_s if grip else 0.0)
        self.target = target
        end = [target[0], target[1], target[2] + retreat, *target[3:]]
        self.motion = {"id": ident, "start": time.monotonic(), "duration": duration,
                       "from": list(self.pose), "to": end, "grip": grip}
        self._event("motion", f"set-point {ident}", target=target, grip=grip)

    def _halt_motion(self, why: str) -> None:
        motion, self.motion = self.motion, None
        if motion is not None:
            self.pose = self._interpolate(motion, time.monotonic())
            self._event("stopped", why, setpoint=motion["id"], gripper=self.gripper)
        self.flags |= TARGET_REACHED

    def _fault(self, code: int, why: str) -> None:
        self._halt_motion(why)
        self.state, self.error_code = FAULT, code
        self._emcy(code, why)

    def _emcy(self, code: int, why: str) -> None:
        if not self.silent:
            self.node.emcy.send(code, 0x01 if code else 0, why.encode()[:5])
        self._event("emcy", why, code=code)

    # -- motion and supervision --------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(0.005):
            with self.lock:
                self._supervise()
                self._step()
            self._send_status()

    def _supervise(self) -> None:
        consumer = self._unsigned(0x1016, 1)
        limit_ms = consumer & 0xFFFF
        if limit_ms and (consumer >> 16) & 0x7F == self.box_node_id and self.box_seen is not None:
            if time.monotonic() - self.box_seen > limit_ms / 1000:  # silent: it hears nothing
                self.box_seen = None
                if self.state in (OE, QSA, SO, RTSO) or self.motion is not None:
                    self._fault(EMCY_HEARTBEAT, "box heartbeat lost")
        if self.motion is not None and not self._nmt_operational():
            self._halt_motion("NMT not operational")

    def _step(self) -> None:
        motion = self.motion
        if motion is None:
            return
        now = time.monotonic()
        if now - motion["start"] < motion["duration"]:
            return
        self.pose = list(motion["to"])
        self.motion = None
        self.completed = motion["id"]
        if motion["grip"] == 1:
            self.gripper = GRIP_HOLDING
        elif motion["grip"] == 2:
            self.gripper = GRIP_OPEN
        self.flags |= TARGET_REACHED
        self._event("reached", f"set-point {motion['id']}")

    @staticmethod
    def _interpolate(motion: dict[str, Any], now: float) -> list[float]:
        share = min(1.0, (now - motion["start"]) / max(motion["duration"], 1e-9))
        return [a + (b - a) * share for a, b in zip(motion["from"], motion["to"], strict=True)]

    def _send_status(self, force: bool = False) -> None:
        if self.silent or not self._nmt_operational():
            return
        pdo = self.node.tpdo[1]
        if not pdo.enabled or not len(pdo):
            return
        with self.lock:
            values = {0x6041: self.statusword, 0x2110: self.accepted, 0x2111: self.completed,
                      0x2112: self.gripper, 0x6061: 1 if self.state == OE else 0,
                      0x603F: self.error_code, 0x1001: 1 if self.state == FAULT else 0}
            key = tuple(values.values())  # compared before encoding: this runs every 5 ms
            periodic = pdo.trans_type is not None and 1 <= pdo.trans_type <= 240
            now = time.monotonic()
            due = bool(pdo.event_timer) and now - self._sent_at >= pdo.event_timer / 1000
            if not force and (periodic or (key == self._last_tpdo and not due)):
                return
            for var in pdo:
                if var.index in values:
                    var.raw = values[var.index]
            self._last_tpdo, self._sent_at = key, now
        try:
            pdo.transmit()
        except Exception:  # noqa: BLE001 - the bus went away: the box will see us lost
            self.silent = True

    def _event(self, kind: str, text: str, **data: Any) -> None:
        entry = {"t": time.time(), "node": self.node.id, "kind": kind, "text": text, **data}
        self.events.append(entry)
        if self.events_path is not None:
            with self.events_path.open("a") as f:
                f.write(json.dumps(entry) + "\n")


def serve(argv: list[str] | None = None, ready: Callable[[ArmTwin], None] | None = None) -> int:
    """Run one twin on a socketcand bridge until SIGTERM (SIGUSR1 = fault, SIGUSR2 = protective stop)."""
    import argparse
    import signal

    from appliance.execution.settings import CanopenSettings
    from drivers.cobots.canopen.network import eds_path, open_bus

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--node-id", type=int, required=True)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=29536)
    parser.add_argument("--channel", default="can0")
    parser.add_argument("--eds", default="framewright-arm")
    parser.add_argument("--speed", type=float, default=0.5, help="tool speed, m/s")
    parser.add_argument("--box-node-id", type=int, default=127)
    parser.add_argument("--events", default=None, help="append events as JSON lines here")
    parser.add_argument("--reach-m", type=float, default=None, help="reach from the base (0 = any)")
    args = parser.parse_args(argv)
    settings = CanopenSettings(interface="socketcand", host=args.host, port=args.port,
                               channel=args.channel)
    network = canopen.Network(open_bus(settings, 5.0))
    network.NOTIFIER_CYCLE = 0.05
    network.connect()
    twin = ArmTwin(args.node_id, eds_path(args.eds), network, args.speed,
                   box_node_id=args.box_node_id, events=args.events, reach_m=args.reach_m)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGUSR1, lambda *_: twin.inject("fault"))
    signal.signal(signal.SIGUSR2, lambda *_: twin.inject("protective_stop"))
    print(f"twin node {args.node_id} on {args.host}:{args.port}", flush=True)
    if ready is not None:
        ready(twin)
    done.wait()
    twin.close()
    network.disconnect()
    return 0


if __name__ == "__main__":
    raise SystemExit(serve())
