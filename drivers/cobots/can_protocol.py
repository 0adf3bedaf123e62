"""Framewright cobot CAN protocol v1 (classic CAN, 11-bit ids, 8-byte frames, little endian).

Every cobot is a node with id N (1..127).

Command, appliance -> cobot, arbitration id ``0x200 + N``:

====  ==========  ===========================================================
byte  field       meaning
====  ==========  ===========================================================
0     opcode      0x01 START, 0x02 CANCEL, 0x03 QUERY, 0x04 PING
1     handle      motion handle 1..255 chosen by the appliance (0 for PING)
2     kind        START only: 1 move, 2 pick, 3 install, 4 co_pick, 5 co_install
3-4   x           START only: target x, uint16, 0.1 inch, design frame
5-6   y           START only: target y, uint16, 0.1 inch, design frame
7     partners    START only: number of coalition partners (0 = alone)
====  ==========  ===========================================================

Status, cobot -> appliance, arbitration id ``0x280 + N``:

====  ==========  ===========================================================
0     opcode      0x10 STATUS (reply to START/CANCEL/QUERY, and unsolicited
                  when a motion ends), 0x11 HEARTBEAT (reply to PING)
1     handle      the motion it is about (0 for HEARTBEAT)
2     state       0 running, 1 succeeded, 2 failed, 3 cancelled, 4 unknown handle;
                  HEARTBEAT: 0 ready, 1 busy, 2 fault
3     error       0 none, 1 motion failed, 2 rejected (bad command), 3 fault
====  ==========  ===========================================================
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

COMMAND_BASE = 0x200
STATUS_BASE = 0x280

START, CANCEL, QUERY, PING = 0x01, 0x02, 0x03, 0x04
STATUS, HEARTBEAT = 0x10, 0x11

KIND_CODES = {"move": 1, "pick": 2, "install": 3, "co_pick": 4, "co_install": 5}
KIND_NAMES = {v: k for k, v in KIND_CODES.items()}

RUNNING, SUCCEEDED, FAILED, CANCELLED, UNKNOWN = 0, 1, 2, 3, 4
ERROR_NONE, ERROR_MOTION, ERROR_REJECTED, ERROR_FAULT = 0, 1, 2, 3
ERROR_TEXT = {
    ERROR_NONE: "",
    ERROR_MOTION: "motion failed",
    ERROR_REJECTED: "command rejected",
    ERROR_FAULT: "cobot fault",
}


@dataclass(frozen=True)
class Command:
    """A decoded command frame."""

    opcode: int
    handle: int
    kind: str | None = None
    x_in: float = 0.0
    y_in: float = 0.0
    partners: int = 0


@dataclass(frozen=True)
class Status:
    """A decoded status frame."""

    opcode: int
    handle: int
    state: int
    error: int = ERROR_NONE


def _tenths(value: float) -> int:
    return max(0, min(0xFFFF, round(value * 10)))


def encode_command(cmd: Command) -> bytes:
    """Eight data bytes of a command frame."""
    kind = KIND_CODES[cmd.kind] if cmd.kind else 0
    return struct.pack(
        "<BBBHHB", cmd.opcode, cmd.handle, kind, _tenths(cmd.x_in), _tenths(cmd.y_in),
        min(cmd.partners, 255),
    )


def decode_command(data: bytes | bytearray) -> Command:
    """A command from frame data (ValueError when malformed)."""
    if len(data) != 8:
        raise ValueError(f"command frame needs 8 bytes, got {len(data)}")
    opcode, handle, kind, x, y, partners = struct.unpack("<BBBHHB", bytes(data))
    if opcode not in (START, CANCEL, QUERY, PING):
        raise ValueError(f"unknown opcode 0x{opcode:02x}")
    if opcode == START and kind not in KIND_NAMES:
        raise ValueError(f"unknown motion kind {kind}")
    name = KIND_NAMES.get(kind) if opcode == START else None
    return Command(opcode, handle, name, x / 10.0, y / 10.0, partners)


def encode_status(status: Status) -> bytes:
    """Eight data bytes of a status frame."""
    return struct.pack("<BBBB4x", status.opcode, status.handle, status.state, status.error)


def decode_status(data: bytes | bytearray) -> Status:
    """A status from frame data (ValueError when malformed)."""
    if len(data) != 8:
        raise ValueError(f"status frame needs 8 bytes, got {len(data)}")
    opcode, handle, state, error = struct.unpack("<BBBB4x", bytes(data))
    if opcode not in (STATUS, HEARTBEAT):
        raise ValueError(f"unknown status opcode 0x{opcode:02x}")
    return Status(opcode, handle, state, error)
