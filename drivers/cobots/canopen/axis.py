"""One CiA 402 drive seen from the box: objects checked against its EDS, set up by SDO, run by PDO.

Standard objects only. Set-up (NMT pre-operational, SDO): heartbeat 1017h/1016h, profile position
6060h = 1, quick stop option 605Ah = 6 (quick-stop ramp 6085h, stay in quick stop active), software
limits 607Dh, following error window 6065h/6066h, homing 6098h/6099h/609Ah/607Ch, and the PDO
mapping, by object (index and sub-index from the EDS, never by position): RPDO controlword 6040h
with target 607Ah, then profile velocity/acceleration/deceleration 6081h/6083h/6084h (by SDO when
the device has no PDO left for them); TPDO statusword 6041h with the mode display 6061h (on
change and every status period), and position actual 6064h with following error 60F4h.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import canopen
from canopen.profiles.p402 import BaseNode402

from appliance.execution.canopen_robots import AxisSettings

# statusword (6041h) bits
SW_FAULT, SW_VOLTAGE, SW_QUICK_STOP, SW_REMOTE = 0x0008, 0x0010, 0x0020, 0x0200
SW_TARGET_REACHED, SW_LIMIT, SW_ACK, SW_FOLLOWING = 0x0400, 0x0800, 0x1000, 0x2000
# controlword (6040h)
CW_ENABLE, CW_QUICK_STOP, CW_NEW_SETPOINT, CW_IMMEDIATELY, CW_FAULT_RESET, CW_HALT = (
    0x000F, 0x0002, 0x0010, 0x0020, 0x0080, 0x0100)
STATES = {(0x4F, 0x00): "not ready to switch on", (0x4F, 0x40): "switch on disabled",
          (0x6F, 0x21): "ready to switch on", (0x6F, 0x23): "switched on",
          (0x6F, 0x27): "operation enabled", (0x4F, 0x0F): "fault reaction active",
          (0x4F, 0x08): "fault", (0x6F, 0x07): "quick stop active"}
PP, HOMING = 1, 6
CIA402 = 0x0192

#: what profile position needs from every drive: (index, sub-index, name)
REQUIRED = [(0x6040, 0, "controlword"), (0x6041, 0, "statusword"), (0x6060, 0, "modes of operation"),
            (0x6061, 0, "modes of operation display"), (0x6064, 0, "position actual value"),
            (0x607A, 0, "target position"), (0x6081, 0, "profile velocity")]
HOMING_OBJECTS = [(0x6098, 0, "homing method"), (0x6099, 1, "homing speeds"), (0x607C, 0, "home offset")]
FACTOR_OBJECTS = [(0x608F, 1, "position encoder resolution"), (0x608F, 2, "position encoder resolution"),
                  (0x6091, 1, "gear ratio"), (0x6091, 2, "gear ratio"), (0x6092, 1, "feed constant"),
                  (0x6092, 2, "feed constant")]


class MissingObject(ValueError):
    """The device description lacks an object the box needs (one line names node and object)."""


def state_name(sw: int) -> str:
    """The CiA 402 state a statusword shows."""
    for (mask, value), name in STATES.items():
        if sw & mask == value:
            return name
    return f"statusword {sw:#06x}"


def has(od: canopen.ObjectDictionary, index: int, sub: int = 0) -> bool:
    """Whether the object dictionary holds index:sub."""
    if index not in od:
        return False
    obj = od[index]
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return sub == 0
    return sub in obj


def profile_time(distance: float, v: float, a: float, d: float) -> float:
    """Duration of a trapezoidal (or triangular) move from rest to rest."""
    if distance <= 0:
        return 0.0
    if distance >= v * v / (2 * a) + v * v / (2 * d):
        return distance / v + v / (2 * a) + v / (2 * d)
    peak = math.sqrt(2 * distance * a * d / (a + d))
    return peak / a + peak / d


@dataclass
class Profile:
    """One axis's part of a move, in drive units (increments, increments/s, increments/s^2)."""

    target: int
    velocity: int
    acceleration: int
    deceleration: int


class Axis:
    """A CiA 402 drive on the shared network; every method is non-blocking unless it says so."""

    def __init__(self, name: str, settings: AxisSettings, eds: Path, status_period_ms: int) -> None:
        self.name = name
        self.settings = settings
        self.eds = eds
        self.node_id = settings.node_id
        self.status_period_ms = status_period_ms
        self.node = BaseNode402(settings.node_id, str(eds))
        self.check(self.node.object_dictionary)
        self.increments = settings.increments_per_unit if isinstance(settings.increments_per_unit, float) else 0.0
        self.values: dict[int, int] = {}  # last TPDO value per object index
        self.status_at: float | None = None  # when the last status TPDO came
        self.heartbeat_at: float | None = None
        self.nmt_state: int | None = None
        self.notes: list[str] = []  # what this drive could not take (shown in info())
        self.cw = 0  # the controlword last sent
        #: the drive reported quick stop active: until the crew acknowledges (release), the box
        #: sends it no enable-operation word (with 605Ah = 5..8 that is transition 16, which
        #: would end the drive's stop), and a drive seen enabled again is sent back into it
        self.quick_stopped = False
        self.acked_once = False
        self.pdo_lock = threading.Lock()
        self.rx: dict[tuple[int, int], Any] = {}
        self.timed = False  # the status PDO has an event timer (so its age tells the drive is alive)
        self.sdo_profile: list[tuple[int, int]] = []  # profile objects without a PDO
        self.on_change: Callable[[], None] = lambda: None

    # -- the description ------------------------------------------------------------------------
    def label(self) -> str:
        return f"node {self.node_id} ({self.eds.name})"

    def check(self, od: canopen.ObjectDictionary) -> None:
        """Refuse a device description that lacks what this axis needs (MissingObject, one line)."""
        need = list(REQUIRED)
        if self.settings.homing is not None:
            need += HOMING_OBJECTS
        if self.settings.increments_per_unit == "factor_group":
            need += FACTOR_OBJECTS
        for index, sub, what in need:
            if not has(od, index, sub):
                where = f"{index:04X}h" + (f":{sub:02X}" if sub else "")
                raise MissingObject(f"{self.label()}: the device description lacks {where} {what}")

    # -- units ------------------------------------------------------------------------------------
    def to_drive(self, value: float) -> int:
        """Robot axis units (mm / degrees) to increments."""
        return round((value - self.settings.offset) * self.settings.direction * self.increments)

    def from_drive(self, increments: int) -> float:
        """Increments to robot axis units."""
        return increments / self.increments * self.settings.direction + self.settings.offset

    def rate(self, per_s: float) -> int:
        """A speed or acceleration in units/s(^2) as increments/s(^2) (at least 1)."""
        return max(1, round(abs(per_s * self.increments)))

    @property
    def position(self) -> float | None:
        """Position actual (6064h) in axis units, from the last TPDO."""
        raw = self.values.get(0x6064)
        return None if raw is None else self.from_drive(raw)

    @property
    def statusword(self) -> int:
        return self.values.get(0x6041, 0)

    # -- set-up (SDO, pre-operational; blocking) ------------------------------------------------
    def configure(self, heartbeat_ms: int, box_node_id: int, box_timeout_ms: int, synced: bool) -> dict[str, Any]:
        """Write the drive's set-up by SDO and map its PDOs; returns its identity."""
        node, s = self.node, self.settings
        sdo = node.sdo
        device_type = sdo[0x1000].raw
        if device_type & 0xFFFF != CIA402:
            raise MissingObject(f"{self.label()}: device type {device_type:#010x} is not a CiA 402 drive")
        identity = {"vendor_id": sdo[0x1018][1].raw, "product": sdo[0x1018][2].raw}
        sdo[0x1017].raw = heartbeat_ms
        if has(node.object_dictionary, 0x1016, 1):
            sdo[0x1016][1].raw = (box_node_id << 16) | box_timeout_ms
        else:
            self.notes.append("no 1016h: it cannot watch the box's heartbeat")
        if s.increments_per_unit == "factor_group":
            self.increments = self._factor_group()
        sdo[0x6060].raw = PP
        decel = s.deceleration or s.acceleration
        self._write_optional(0x605A, 0, 6, "quick stop option")  # quick-stop ramp, stay in QSA
        self._write_optional(0x6085, 0, self.rate(s.quick_stop_deceleration or 4 * decel), "quick stop deceleration")
        self._write_optional(0x6083, 0, self.rate(s.acceleration), "profile acceleration")
        self._write_optional(0x6084, 0, self.rate(decel), "profile deceleration")
        sdo[0x6081].raw = self.rate(s.velocity)
        lo, hi = sorted((self.to_drive(s.min), self.to_drive(s.max)))
        if self._write_optional(0x607D, 1, lo, "software position limit"):
            sdo[0x607D][2].raw = hi
        self._write_optional(0x6065, 0, self.rate(s.following_error), "following error window")
        self._write_optional(0x6066, 0, s.following_error_ms, "following error time out")
        if s.homing is not None:
            h = s.homing
            sdo[0x6098].raw = h.method
            sdo[0x6099][1].raw = self.rate(h.speed_switch)
            if has(node.object_dictionary, 0x6099, 2):
                sdo[0x6099][2].raw = self.rate(h.speed_zero)
            self._write_optional(0x609A, 0, self.rate(h.acceleration), "homing acceleration")
            sdo[0x607C].raw = round(h.offset * self.increments)
        self._map(synced)
        node.setup_402_state_machine(read_pdos=False)
        return identity

    def _write_optional(self, index: int, sub: int, value: int, what: str) -> bool:
        if not has(self.node.object_dictionary, index, sub):
            self.notes.append(f"no {index:04X}h {what}")
            return False
        obj = self.node.sdo[index] if sub == 0 else self.node.sdo[index][sub]
        obj.raw = value
        return True

    def _factor_group(self) -> float:
        sdo = self.node.sdo
        enc = sdo[0x608F][1].raw / max(1, sdo[0x608F][2].raw)
        gear = sdo[0x6091][1].raw / max(1, sdo[0x6091][2].raw)
        feed = sdo[0x6092][1].raw / max(1, sdo[0x6092][2].raw) * self.settings.feed_unit
        if feed <= 0 or enc <= 0:
            raise MissingObject(f"{self.label()}: the factor group gives no scale (feed {feed}, encoder {enc})")
        return enc * gear / feed

    def _map(self, synced: bool) -> None:
        """RPDOs and TPDOs by object; what has no room goes by SDO (profile) or is left out (60F4h)."""
        od = self.node.object_dictionary
        rx_groups = [[(0x6040, 0), (0x607A, 0)], [(0x6081, 0), (0x6083, 0)], [(0x6084, 0)]]
        tx_groups = [[(0x6041, 0), (0x6061, 0)], [(0x6064, 0), (0x60F4, 0)]]
        self.rx = {}
        self.sdo_profile = []
        rpdos = [self.node.rpdo[n] for n in sorted(self.node.rpdo.map or {}) if has(od, 0x1400 + n - 1, 1)]
        for n, pdo in enumerate(rpdos):
            self.rx.update(self._fill(pdo, rx_groups[n] if n < len(rx_groups) else [], 255))
            pdo.save()
        for group in rx_groups[len(rpdos):]:
            self.sdo_profile += [(i, s) for i, s in group if has(od, i, s)]
        if (0x6040, 0) not in self.rx:
            raise MissingObject(f"{self.label()}: no receive PDO can carry the controlword 6040h")
        tpdos = [self.node.tpdo[n] for n in sorted(self.node.tpdo.map or {}) if has(od, 0x1800 + n - 1, 1)]
        for n, pdo in enumerate(tpdos):
            self._fill(pdo, tx_groups[n] if n < len(tx_groups) else [], 1 if synced else 255)
            if has(od, 0x1800 + n, 5):
                pdo.event_timer = self.status_period_ms
                self.timed = self.timed or n == 0
            elif n == 0:
                self.notes.append("no event timer: the status PDO comes only on change")
            pdo.add_callback(self._on_tpdo)
            pdo.save()
        if len(tpdos) < 2:
            raise MissingObject(f"{self.label()}: two transmit PDOs are needed (status, position)")

    def _fill(self, pdo: Any, group: list[tuple[int, int]], trans_type: int) -> dict[tuple[int, int], Any]:
        """Map `group`'s objects the description has into `pdo` (cleared first); enabled if any."""
        od = self.node.object_dictionary
        pdo.read(from_od=True)
        pdo.clear()
        mapped = {(i, s): pdo.add_variable(i, s) for i, s in group if has(od, i, s)}
        pdo.enabled = bool(mapped)
        pdo.trans_type = trans_type
        return mapped

    def _on_tpdo(self, pdo: Any) -> None:
        for var in pdo:
            if var.index:  # canopen pads a fixed-length mapping with 0000h dummies
                self.values[var.index] = var.raw
        if any(var.index == 0x6041 for var in pdo):
            self.status_at = time.monotonic()
            name = state_name(self.statusword)
            if name == "quick stop active":
                self.quick_stopped = True
            elif self.quick_stopped and name == "operation enabled":
                self.control(CW_QUICK_STOP)  # left its stop without the crew (a word sent before it showed)
        self.on_change()

    # -- commands (PDO; any thread) ---------------------------------------------------------------
    def control(self, word: int) -> None:
        """Send the controlword (with the target last set, as they share a PDO); an enable-operation
        word is not sent to a drive that reported a quick stop the crew has not acknowledged."""
        if self.quick_stopped and word & CW_ENABLE == CW_ENABLE:
            return
        with self.pdo_lock:
            var = self.rx[(0x6040, 0)]
            var.raw = word
            var.pdo_parent.transmit()
            self.cw = word

    def send_profile(self, profile: Profile) -> None:
        """Velocity, acceleration, deceleration for the next set-point (PDO, else SDO: not from callbacks)."""
        values = {(0x6081, 0): profile.velocity, (0x6083, 0): profile.acceleration,
                  (0x6084, 0): profile.deceleration}
        with self.pdo_lock:
            pdos: dict[int, Any] = {}
            for key, value in values.items():
                var = self.rx.get(key)
                if var is not None:
                    var.raw = value
                    pdos[id(var.pdo_parent)] = var.pdo_parent
            for pdo in pdos.values():
                pdo.transmit()
        for index, sub in self.sdo_profile:
            self.node.sdo[index].raw = values[(index, sub)]

    def set_point(self, target: int, immediately: bool = False) -> None:
        """A new set-point: bit 4 low first if it is still high, then target with bit 4 high."""
        with self.pdo_lock:
            self.rx[(0x607A, 0)].raw = target
        if self.cw & CW_NEW_SETPOINT:
            self.control(self.cw & ~(CW_NEW_SETPOINT | CW_HALT))
        self.control(CW_ENABLE | CW_NEW_SETPOINT | (CW_IMMEDIATELY if immediately else 0))

    def release(self) -> None:
        """The crew acknowledged the drive's quick stop: enable-operation words go out again."""
        self.quick_stopped = False

    def enabled(self) -> bool:
        return not self.quick_stopped and state_name(self.statusword) == "operation enabled"

    def acknowledged(self) -> bool:
        """Set-point acknowledged (bit 12), in operation enabled: bits a stopped drive keeps do not count."""
        return self.enabled() and bool(self.statusword & SW_ACK)

    def reached(self) -> bool:
        """Target reached, with the set-point handshake finished (bit 12 low again), in operation
        enabled: a quick stop's end also sets bit 10 (the drive halted), which is no arrival."""
        sw = self.statusword
        return self.enabled() and bool(sw & SW_TARGET_REACHED) and not sw & SW_ACK
