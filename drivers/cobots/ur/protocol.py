"""UR wire formats: RTDE (protocol 2) packages, field types, robot and safety mode codes.

Follows Universal Robots' "Real-Time Data Exchange (RTDE) Guide" and the mode tables of the
e-Series script manual; shared by the emulator and the tests that read its streams.
"""

from __future__ import annotations

import re
import socket
import struct
from collections.abc import Sequence
from typing import Any

HEADER = struct.Struct(">HB")

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

# RTDE type name -> struct format (big endian, no padding).
TYPE_FORMATS = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

_V6 = "VECTOR6D"
OUTPUTS: dict[str, str] = {
    "timestamp": "DOUBLE",
    "target_q": _V6, "target_qd": _V6, "target_qdd": _V6, "target_current": _V6,
    "target_moment": _V6, "actual_q": _V6, "actual_qd": _V6, "actual_current": _V6,
    "joint_control_output": _V6, "actual_TCP_pose": _V6, "actual_TCP_speed": _V6,
    "actual_TCP_force": _V6, "target_TCP_pose": _V6, "target_TCP_speed": _V6,
    "actual_digital_input_bits": "UINT64", "joint_temperatures": _V6,
    "actual_execution_time": "DOUBLE", "robot_mode": "INT32", "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32", "safety_status": "INT32", "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": _V6,
    "actual_digital_output_bits": "UINT64", "runtime_state": "UINT32",
    "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32", "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE", "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE", "euromap67_input_bits": "UINT32",
    "euromap67_output_bits": "UINT32", "euromap67_24V_voltage": "DOUBLE",
    "euromap67_24V_current": "DOUBLE", "tool_mode": "UINT32", "tool_analog_input_types": "UINT32",
    "tool_analog_input0": "DOUBLE", "tool_analog_input1": "DOUBLE",
    "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE", "tool_temperature": "DOUBLE",
    "tcp_force_scalar": "DOUBLE", "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32", "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32", "ft_raw_wrench": _V6, "payload": "DOUBLE",
    "payload_cog": "VECTOR3D", "payload_inertia": _V6, "script_control_line": "UINT32",
    "actual_TCP_speed_scalar": "DOUBLE",
}
INPUTS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": _V6,
}
_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")


def register_type(name: str, direction: str) -> str | None:
    """The RTDE type of an int/double/bit register field, None if `name` is not one."""
    m = _REGISTER.match(name)
    if m is None or m.group(1) != direction:
        return None
    kind, index = m.group(2), int(m.group(3))
    limit = 128 if kind == "bit" else 48
    if kind == "bit" and index < 64:
        return None
    if index >= limit:
        return None
    return {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}[kind]


def field_type(name: str, direction: str) -> str:
    """RTDE type of an output ('output') or input ('input') field; 'NOT_FOUND' if unknown."""
    table = OUTPUTS if direction == "output" else INPUTS
    return table.get(name) or register_type(name, direction) or "NOT_FOUND"


def recipe_struct(types: Sequence[str]) -> struct.Struct:
    """The struct that packs one data package body (after the recipe id) of these types."""
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def flatten(values: Sequence[Any]) -> list[Any]:
    """Vector fields expanded in place, for struct.pack."""
    out: list[Any] = []
    for v in values:
        if isinstance(v, (list, tuple)):
            out.extend(v)
        else:
            out.append(v)
    return out


def unflatten(flat: Sequence[Any], types: Sequence[str]) -> list[Any]:
    """Values from struct.unpack regrouped per field (vectors become lists)."""
    out: list[Any] = []
    i = 0
    for t in types:
        n = int(TYPE_FORMATS[t][0]) if TYPE_FORMATS[t][0].isdigit() else 1
        out.append(list(flat[i : i + n]) if n > 1 else flat[i])
        i += n
    return out


def package(kind: int, payload: bytes = b"") -> bytes:
    """One RTDE package: size (header included), type, payload."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


def read_exact(sock: socket.socket, n: int) -> bytes:
    """Exactly n bytes from the socket (ConnectionError when it closes)."""
    chunks = []
    while n > 0:
        chunk = sock.recv(n)
        if not chunk:
            raise ConnectionError("peer closed the connection")
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def read_package(sock: socket.socket) -> tuple[int, bytes]:
    """One RTDE package from the socket: (type, payload)."""
    size, kind = HEADER.unpack(read_exact(sock, HEADER.size))
    if size < HEADER.size:
        raise ConnectionError(f"bad RTDE package size {size}")
    return kind, read_exact(sock, size - HEADER.size)


def text_message(message: str, source: str = "URControl", level: int = 1) -> bytes:
    """A protocol-2 text message package (level 0 exception .. 3 info)."""
    m, s = message.encode()[:255], source.encode()[:255]
    return package(TEXT_MESSAGE, bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([level]))


# Robot modes (RTDE robot_mode, dashboard "robotmode").
ROBOT_MODES = {
    -1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
    4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE",
}
POWER_OFF, POWER_ON, IDLE, RUNNING = 3, 4, 5, 7
# Safety modes (RTDE safety_mode / safety_status, dashboard "safetystatus").
SAFETY_MODES = {
    1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
    10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}
NORMAL, PROTECTIVE_STOP, SYSTEM_EMERGENCY_STOP, ROBOT_EMERGENCY_STOP, FAULT = 1, 3, 6, 7, 9
# safety_status_bits bit numbers.
SAFETY_BITS = {
    NORMAL: 0, 2: 1, PROTECTIVE_STOP: 2, 4: 3, 5: 4, SYSTEM_EMERGENCY_STOP: 5,
    ROBOT_EMERGENCY_STOP: 6, 8: 8, FAULT: 9,
}
BIT_EMERGENCY_STOPPED = 7
# Runtime (program) states.
STOPPING, STOPPED, PLAYING, PAUSING, PAUSED, RESUMING = range(6)
RUNTIME_STATES = {0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED", 5: "RESUMING"}


def safety_status_bits(safety_mode: int) -> int:
    """safety_status_bits for a safety mode (e-stops also set 'emergency stopped')."""
    bits = 1 << SAFETY_BITS.get(safety_mode, 0)
    if safety_mode in (SYSTEM_EMERGENCY_STOP, ROBOT_EMERGENCY_STOP):
        bits |= 1 << BIT_EMERGENCY_STOPPED
    if safety_mode not in (NORMAL, 2):
        bits |= 1 << 10  # stopped due to safety
    return bits
