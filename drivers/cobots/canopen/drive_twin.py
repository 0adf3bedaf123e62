"""An independent CiA 402 servo drive simulator: one `DriveTwin` per node, several in one process.

Written from the standard's tables, not from the box's driver (it imports nothing of it): the
device state machine (controlword commands and the transitions 0-16, statusword state bits),
profile position mode (6060h = 1: set-point on the rising edge of controlword bit 4, acknowledged
by statusword bit 12, change-immediately bit 5, halt bit 8, target reached bit 10, trapezoidal
profile from 6081h/6083h/6084h), homing mode (6060h = 6: methods 35/37 take the current
position, the others run to a simulated switch at 6099h speeds; bit 12 attained, bit 13 error),
software position limits 607Dh (target clamped, bit 11), following error window 6065h/6066h
(bit 13 and a fault, EMCY 8611h), quick stop 605Ah with the 6085h ramp, and the consumer
heartbeat 1016h (the box lost: fault 8130h). Positions are increments; one simplification: a
set-point changed while moving restarts its profile from the present position at rest.
Run: `python -m drivers.cobots.canopen.drive_twin --nodes 11,12,13,14 --port 29536`; it reads
commands on stdin (`inject NODE KIND`, `ping N`) and prints one JSON line per event.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import canopen

# statusword state encodings (CiA 402 table "state coding") and bits
NRTSO, SOD, RTSO, SO, OE, QSA, FRA, FAULT = "NRTSO", "SOD", "RTSO", "SO", "OE", "QSA", "FRA", "FAULT"
STATE_BITS = {NRTSO: 0x0000, SOD: 0x0040, RTSO: 0x0021, SO: 0x0023, OE: 0x0027, QSA: 0x0007,
              FRA: 0x000F, FAULT: 0x0008}
VOLTAGE, QUICK_STOP_OFF, REMOTE, REACHED, LIMIT, BIT12, BIT13 = 0x10, 0x20, 0x200, 0x400, 0x800, 0x1000, 0x2000
DEVICE_TYPE_SERVO = 0x00020192  # CiA 402, servo drive
EMCY_FOLLOWING, EMCY_HEARTBEAT, EMCY_DRIVE, EMCY_VOLTAGE = 0x8611, 0x8130, 0x5530, 0x3220


def _command(cw: int) -> str:
    """The device control command a controlword carries (CiA 402 table of command coding)."""
    if not cw & 0x02:
        return "disable_voltage"
    if not cw & 0x04:
        return "quick_stop"
    if cw & 0x0F == 0x06 or cw & 0x07 == 0x06:
        return "shutdown"
    if cw & 0x0F == 0x07:
        return "switch_on"
    if cw & 0x0F == 0x0F:
        return "enable_operation"
    return "none"


class Profile:
    """Constant-acceleration phases from (p0, v0): a trapezoid, or a ramp to a stop."""

    def __init__(self, p0: float, v0: float, phases: list[tuple[float, float]], t0: float) -> None:
        self.p0, self.v0, self.phases, self.t0 = p0, v0, phases, t0
        self.duration = sum(d for d, _ in phases)

    @classmethod
    def move(cls, p0: float, p1: float, v: float, a: float, d: float, t0: float) -> Profile:
        dist, sign = abs(p1 - p0), (1.0 if p1 >= p0 else -1.0)
        v, a, d = max(v, 1e-9), max(a, 1e-9), max(d, 1e-9)
        if dist >= v * v / (2 * a) + v * v / (2 * d):
            phases = [(v / a, sign * a), ((dist - v * v / (2 * a) - v * v / (2 * d)) / v, 0.0), (v / d, -sign * d)]
        else:
            peak = math.sqrt(2 * dist * a * d / (a + d))
            phases = [(peak / a, sign * a), (peak / d, -sign * d)]
        return cls(p0, 0.0, phases, t0)

    @classmethod
    def stop(cls, p0: float, v0: float, decel: float, t0: float) -> Profile:
        decel = max(decel, 1e-9)
        return cls(p0, v0, [(abs(v0) / decel, -math.copysign(decel, v0))], t0)

    def at(self, now: float) -> tuple[float, float]:
        """(position, velocity) at a time."""
        t, p, v = max(0.0, now - self.t0), self.p0, self.v0
        for duration, acc in self.phases:
            step = min(t, duration)
            p, v, t = p + v * step + 0.5 * acc * step * step, v + acc * step, t - step
            if t <= 0:
                break
        return p, v

    def done(self, now: float) -> bool:
        return now - self.t0 >= self.duration


class DriveTwin:
    """One simulated CiA 402 servo axis: canopen's LocalNode answering from its own EDS."""

    def __init__(self, node_id: int, eds: str | Path, network: canopen.Network, box_node_id: int = 127,
                 emit: Callable[[dict[str, Any]], None] | None = None, position: int = 0,
                 switch_at: int = 0) -> None:
        self.node = canopen.LocalNode(node_id, str(eds))
        self.id = node_id
        self.network = network
        self.box_node_id = box_node_id
        self.emit = emit or (lambda e: None)
        self.lock = threading.RLock()
        self.state = SOD
        self.voltage = True
        self.cw = 0
        self.bits = 0  # REACHED | LIMIT | BIT12 | BIT13
        self.position = float(position)  # actual (increments)
        self.demand = float(position)
        self.switch_at = switch_at
        self.profile: Profile | None = None
        self.pending: tuple[int, bool] | None = None
        self.homing = False
        self.homed = False
        self.jammed = False
        self.silent = False
        self.enable_on_start = False  # stands for a person enabling the drive at its own panel
        self.error_code = 0
        self.following_since: float | None = None
        self.box_seen: float | None = None
        self.sent: dict[int, tuple[tuple[int, ...], float]] = {}
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        network.add_node(self.node)
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x700 + box_node_id, self._on_box)
        network.subscribe(0x80, self._on_sync)
        for rpdo in self.node.rpdo.values():
            rpdo.add_callback(self._on_rpdo)
        self.node.nmt.send_command(0x80)  # boot-up: pre-operational

    # -- object access ------------------------------------------------------------------------------
    def _u(self, index: int, sub: int = 0, signed: bool = False) -> int:
        """A parameter as written (or the EDS default), not through the live values of _on_read."""
        try:
            data = self.node.data_store[index][sub]
        except KeyError:
            try:
                obj = self.node._find_object(index, sub)
            except (KeyError, canopen.sdo.SdoAbortedError):
                return 0
            default = obj.value if obj.value is not None else obj.default
            if default is None:
                return 0
            data = obj.encode_raw(default)
        return int.from_bytes(data, "little", signed=signed)

    def _has(self, index: int, sub: int = 0) -> bool:
        od = self.node.object_dictionary
        if index not in od:
            return False
        obj = od[index]
        return sub == 0 if isinstance(obj, canopen.objectdictionary.ODVariable) else sub in obj

    @property
    def mode(self) -> int:
        return self._u(0x6060, 0, signed=True)

    @property
    def statusword(self) -> int:
        sw = STATE_BITS[self.state] | REMOTE | self.bits
        if self.voltage and self.state not in (SOD, NRTSO):
            sw |= VOLTAGE
        if self.state not in (QSA,) and self.state in (RTSO, SO, OE):
            sw |= QUICK_STOP_OFF
        return sw

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        live: dict[int, Callable[[], int]] = {
            0x6041: lambda: self.statusword, 0x6061: lambda: self.mode, 0x6064: lambda: round(self.position),
            0x6062: lambda: round(self.demand), 0x60F4: lambda: round(self.demand - self.position),
            0x603F: lambda: self.error_code, 0x1001: lambda: 0x01 if self.state == FAULT else 0}
        value = live.get(index)
        if value is not None:
            return value()
        if subindex in self.node.data_store.get(index, {}) or od.value is not None or od.default is not None:
            return None  # as written, or the file's value
        # a vendor file may give no value: answer as a real drive would, not with an abort
        return DEVICE_TYPE_SERVO if index == 0x1000 else 0

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        if index == 0x6040 and not self.silent:
            with self.lock:
                self._control(struct.unpack("<H", data[:2])[0])

    def _on_rpdo(self, pdo: Any) -> None:
        if self.silent or self.node.nmt.state != "OPERATIONAL":
            return
        entries = sorted(((v.index, v.subindex, v.get_data()) for v in pdo), key=lambda e: e[0] == 0x6040)
        for index, sub, data in entries:  # the controlword acts on the values beside it
            self.node.set_data(index, sub, data)

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.silent or len(data) < 2 or data[1] not in (0, self.id):
            return
        if data[0] == 0x01:
            self.node.rpdo.read()
            self.node.tpdo.read()
            self.sent.clear()
            if self.enable_on_start and self.state == SOD and self.voltage:
                self.enable_on_start = False  # once, at the first start after power-up
                with self.lock:
                    self.state = OE
                    self.cw = 0x000F
                    self._event("state", state=self.state, why="enabled at the drive (--enable-on-start)")
        elif data[0] in (0x02, 0x80, 0x81, 0x82):  # left operational: 6007h abort -> quick stop
            with self.lock:
                if self.state == OE:
                    self._stop("NMT left operational", self._u(0x6085) or 1, QSA)

    def _on_box(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not self.silent:
            self.box_seen = time.monotonic()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if not self.silent:
            self._send_tpdos(sync=True)

    # -- the device control state machine -----------------------------------------------------------
    def _control(self, cw: int) -> None:
        prev, self.cw = self.cw, cw
        if cw & 0x80 and not prev & 0x80:  # fault reset (transition 15), rising edge
            if self.state == FAULT and not self.jammed:
                self.state, self.error_code, self.bits = SOD, 0, self.bits & ~BIT13
                self.node.emcy.reset()
                self._event("fault_reset")
            return
        if self.state in (FAULT, FRA):
            return
        command, before = _command(cw), self.state
        if command == "disable_voltage":
            if self.state == OE:
                self._halt_now()
            self.state = SOD  # transitions 7, 9, 10, 12
        elif command == "quick_stop":
            if self.state == OE:  # transition 11
                option = self._u(0x605A, 0, signed=True) if self._has(0x605A) else 2
                self._stop("quick stop", self._u(0x6085) or self._u(0x6084) or 1,
                           QSA if option >= 5 else SOD)
            elif self.state in (RTSO, SO):
                self.state = SOD  # transitions 7, 10
        elif command == "shutdown":
            if self.state in (SOD, SO, OE) and self.voltage:  # transitions 2, 6, 8
                if self.state == OE:
                    self._halt_now()
                self.state = RTSO
        elif command == "switch_on":
            if self.state == RTSO:
                self.state = SO  # transition 3
            elif self.state == OE:
                self._halt_now()
                self.state = SO  # transition 5
        elif command == "enable_operation":
            if self.state == RTSO:
                self.state = SO  # 3, then 4
            if self.state == SO or (self.state == QSA and self._u(0x605A, 0, signed=True) >= 5):
                self.state = OE  # transitions 4, 16
        if self.state != before:
            self._event("state", state=self.state)
        if self.state == OE:
            self._operate(cw, prev)
        if self.state != before:
            self._send_tpdos()  # an event-driven TPDO goes on the change, not at the next tick

    def _operate(self, cw: int, prev: int) -> None:
        rising = bool(cw & 0x10 and not prev & 0x10)
        if self.mode == 6:
            if rising and not self.homing:
                self._start_homing()
            return
        if self.mode != 1:
            return
        if cw & 0x100:  # halt (605Dh: slow down on the deceleration ramp)
            if self.profile is not None and not prev & 0x100:
                self._stop("halt", self._u(0x6084) or self._u(0x6083) or 1, OE)
            return
        if rising:
            target = self._u(0x607A, 0, signed=True)
            if cw & 0x40:  # relative
                target += round(self.demand)
            self.pending = (target, bool(cw & 0x20))
            self.bits |= BIT12
            if self.profile is None or cw & 0x20:
                self._accept()
        elif not cw & 0x10:
            self.bits &= ~BIT12

    def _accept(self) -> None:
        if self.pending is None:
            return
        target, immediately = self.pending
        self.pending = None
        lo, hi = self._u(0x607D, 1, signed=True), self._u(0x607D, 2, signed=True)
        self.bits &= ~(REACHED | LIMIT)
        if self._has(0x607D, 1) and lo < hi and not lo <= target <= hi:
            target = min(max(target, lo), hi)
            self.bits |= LIMIT
        v, a = self._u(0x6081), self._u(0x6083) or 1
        d = self._u(0x6084) or a
        now = time.monotonic()
        self.profile = Profile.move(self.demand, float(target), float(v), float(a), float(d), now)
        self._event("setpoint", target=target, velocity=v, acceleration=a, deceleration=d,
                    immediately=immediately, limited=bool(self.bits & LIMIT), homed=self.homed)

    def _stop(self, why: str, decel: int, then: str) -> None:
        now = time.monotonic()
        p, v = self.profile.at(now) if self.profile is not None else (self.demand, 0.0)
        was_moving = self.profile is not None
        self.profile = Profile.stop(p, v, float(decel), now) if was_moving else None
        self.pending = None
        self.state = then
        self._event("stopped", why=why, moving=was_moving)
        if not was_moving:
            self.bits |= REACHED

    def _halt_now(self) -> None:
        if self.profile is not None:
            self._stop("disabled", self._u(0x6085) or 1 << 30, self.state)

    def _start_homing(self) -> None:
        method = self._u(0x6098, 0, signed=True)
        self.bits &= ~(BIT12 | BIT13 | REACHED)
        self.homing = True
        now = time.monotonic()
        self._event("homing", method=method)
        if method in (35, 37):
            self.profile = None
        else:
            speed = self._u(0x6099, 1) or 1
            acc = self._u(0x609A) or speed * 4
            self.profile = Profile.move(self.demand, float(self.switch_at), float(speed), float(acc), float(acc), now)

    def _finish_homing(self) -> None:
        offset = self._u(0x607C, 0, signed=True)
        self.position = self.demand = float(offset)
        self.profile = None
        self.homing, self.homed = False, True
        self.bits |= BIT12 | REACHED
        self._event("homed", position=offset)

    def _fault(self, code: int, why: str) -> None:
        if self.state == FAULT:
            return
        now = time.monotonic()
        if self.profile is not None:
            p, v = self.profile.at(now)
            self.profile = Profile.stop(p, v, float(self._u(0x6085) or 1 << 30), now)
        self.pending, self.homing = None, False
        self.state, self.error_code = FAULT, code
        if not self.silent:
            self.node.emcy.send(code, 0x01, why.encode()[:5])
        self._event("fault", code=code, why=why)

    # -- time -------------------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        """Advance the motion, supervise, send what is due (the process's tick, every few ms)."""
        with self.lock:  # a silent drive goes on: it moves, and misses the box's heartbeat
            self._supervise(now)
            if self.profile is not None:
                self.demand = self.profile.at(now)[0]
                if not self.jammed:
                    self.position = self.demand
                if self.profile.done(now):
                    self.profile = None
                    if self.homing:
                        self._finish_homing()
                    else:
                        self.bits |= REACHED
                        self._event("reached", position=round(self.position))
                        if self.pending is not None:
                            self._accept()
            elif self.homing:
                self._finish_homing()
            self._following(now)
        self._send_tpdos()

    def _supervise(self, now: float) -> None:
        consumer = self._u(0x1016, 1) if self._has(0x1016, 1) else 0
        limit_ms = consumer & 0xFFFF
        if limit_ms and (consumer >> 16) & 0x7F == self.box_node_id and self.box_seen is not None:
            if now - self.box_seen > limit_ms / 1000:
                self.box_seen = None
                if self.state in (OE, QSA, SO, RTSO):
                    self._fault(EMCY_HEARTBEAT, "box heartbeat lost")

    def _following(self, now: float) -> None:
        window = self._u(0x6065) if self._has(0x6065) else 0
        if not window or self.state != OE or abs(self.demand - self.position) <= window:
            self.following_since = None
            return
        self.following_since = self.following_since or now
        if now - self.following_since >= (self._u(0x6066) or 0) / 1000:
            self.bits |= BIT13
            self._fault(EMCY_FOLLOWING, "following error")

    def _send_tpdos(self, sync: bool = False) -> None:
        if self.silent or self.node.nmt.state != "OPERATIONAL":
            return
        now = time.monotonic()
        for n, pdo in (self.node.tpdo.map or {}).items():
            if not pdo.enabled or not len(pdo):
                continue
            with self.lock:
                values = [self._on_read(v.index, v.subindex, None) for v in pdo]
            key = tuple(v if v is not None else 0 for v in values)
            periodic = pdo.trans_type is not None and 1 <= pdo.trans_type <= 240
            last, at = self.sent.get(n, (None, 0.0))
            timer = (pdo.event_timer or 0) / 1000
            changed = key != last and not any(v.index in (0x6064, 0x60F4, 0x6062) for v in pdo)
            due = timer and now - at >= timer
            if (periodic and not sync) or (not periodic and not (changed or due or last is None)):
                continue
            for var, value in zip(pdo, values, strict=True):
                if value is not None:
                    var.raw = value
            self.sent[n] = (key, now)
            try:
                pdo.transmit()
            except Exception:  # noqa: BLE001 - the bus went away: the box sees this node lost
                self.silent = True

    # -- faults a test makes ------------------------------------------------------------------------------
    def inject(self, kind: str) -> None:
        """fault, jam (following error), quick_stop (its own quick-stop input), power_off / power_on
        (power stage voltage: an emergency stop cutting it), lost (silent), nmt_stop (goes pre-operational)."""
        with self.lock:  # the new state on the bus at once, before a word the box sent can undo it
            self._inject(kind)
            self._send_tpdos()

    def _inject(self, kind: str) -> None:
        if kind == "fault":
            self._fault(EMCY_DRIVE, "drive hardware fault (simulated)")
        elif kind == "jam":
            self.jammed = True
            self._event("jammed")
        elif kind == "unjam":
            self.jammed = False
        elif kind == "quick_stop":
            if self.state == OE:
                self._stop("quick stop input", self._u(0x6085) or 1, QSA)
        elif kind == "power_off":
            self.voltage = False
            if self.state in (OE, SO, RTSO, QSA):
                self._halt_now()
                self.state = SOD
            self.node.emcy.send(EMCY_VOLTAGE, 0x04, b"estop")
            self._event("power_off")
        elif kind == "power_on":
            self.voltage = True
        elif kind == "lost":  # its cable cut: it neither hears nor answers (SDO included)
            self.silent = True
            self._leave()
            self._event("silent")
        elif kind == "nmt_stop":
            self.node.nmt.state = "PRE-OPERATIONAL"
            if self.state == OE:
                self._stop("NMT left operational", self._u(0x6085) or 1, QSA)
        else:
            raise ValueError(f"unknown fault {kind!r}")

    def _event(self, kind: str, **data: Any) -> None:
        self.emit({"t": time.time(), "node": self.id, "kind": kind, "position": round(self.position),
                   "outputs": self._u(0x60FE, 1) if self._has(0x60FE, 1) else 0, **data})

    def _leave(self) -> None:
        if self.node.network is not self.network:
            return
        self.node.nmt.stop_heartbeat()
        self.network.unsubscribe(0, self._on_nmt)
        self.network.unsubscribe(0x700 + self.box_node_id, self._on_box)
        self.network.unsubscribe(0x80, self._on_sync)
        self.node.remove_network()

    def close(self) -> None:
        self._leave()


class DriveRack:
    """The drives of one robot in one process: a tick thread steps them all, outputs are watched."""

    def __init__(self, twins: list[DriveTwin], tick_s: float = 0.005) -> None:
        self.twins = {t.id: t for t in twins}
        self.tick_s = tick_s
        self._outputs = {t.id: 0 for t in twins}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="drive-rack", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.tick_s):
            now = time.monotonic()
            for twin in self.twins.values():
                twin.step(now)
                out = twin._u(0x60FE, 1) if twin._has(0x60FE, 1) else 0
                if out != self._outputs[twin.id]:
                    self._outputs[twin.id] = out
                    twin._event("outputs")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        for twin in self.twins.values():
            twin.close()


def main(argv: list[str] | None = None) -> int:
    """Serve a robot's drives on a socketcand bridge; stdin: `inject NODE KIND`; stdout: events."""
    import argparse

    from appliance.execution.settings import CanopenSettings
    from drivers.cobots.canopen.descriptions import readable
    from drivers.cobots.canopen.network import eds_path, open_bus

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", required=True, help="node ids, comma separated (ID or ID=EDS)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=29536)
    parser.add_argument("--channel", default="can0")
    parser.add_argument("--eds", default="framewright-axis")
    parser.add_argument("--box-node-id", type=int, default=127)
    parser.add_argument("--events", default=None, help="also append events here (JSON lines)")
    parser.add_argument("--serve", action="store_true", help="keep serving when stdin closes (services)")
    parser.add_argument("--enable-on-start", action="store_true",
                        help="each drive enables itself at its first NMT start (a person enabled it at the drive)")
    parser.add_argument("--position", type=int, default=0, help="increments at power-up (unhomed)")
    args = parser.parse_args(argv)
    network = canopen.Network(open_bus(CanopenSettings(interface="socketcand", host=args.host, port=args.port,
                                                       channel=args.channel), 5.0))
    network.NOTIFIER_CYCLE = 0.05
    network.connect()
    lock = threading.Lock()
    log = Path(args.events).open("a") if args.events else None

    def emit(event: dict[str, Any]) -> None:
        line = json.dumps(event)
        with lock:
            print(line, flush=True)
            if log is not None:
                log.write(line + "\n")
                log.flush()

    twins = []
    for item in args.nodes.split(","):
        node, _, eds = item.partition("=")
        twins.append(DriveTwin(int(node), readable(eds_path(eds or args.eds))[0], network, args.box_node_id, emit,
                               position=args.position))
    for twin in twins:
        twin.enable_on_start = args.enable_on_start
    rack = DriveRack(twins)
    print(json.dumps({"kind": "ready", "nodes": sorted(rack.twins)}), flush=True)
    quit_asked = False
    for line in sys.stdin:
        words = line.split()
        if len(words) == 3 and words[0] == "inject" and int(words[1]) in rack.twins:
            rack.twins[int(words[1])].inject(words[2])
        elif len(words) == 2 and words[0] == "ping":  # every event before this line is out
            emit({"kind": "pong", "n": words[1]})
        elif words == ["quit"]:
            quit_asked = True
            break
    if args.serve and not quit_asked:  # a service's twin (stdin closed): serve until terminated
        threading.Event().wait()
    rack.close()
    network.disconnect()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
