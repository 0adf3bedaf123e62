"""The UR emulator's wire protocols, spoken byte by byte (UR's RTDE guide and dashboard manual)."""

from __future__ import annotations

import random
import socket
import struct
from collections.abc import Iterator

import pytest

from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.emulator import Emulator, EmulatorSettings
from tests.drivers.ur.rig import wait_for


@pytest.fixture(scope="module")
def emu() -> Iterator[Emulator]:
    for _ in range(5):
        host = f"127.{random.randint(20, 250)}.{random.randint(1, 250)}.{random.randint(2, 250)}"
        try:
            e = Emulator(EmulatorSettings(host=host, power_on_s=0.05, brake_release_s=0.05,
                                          unlock_delay_s=0.3)).start()
            break
        except OSError:
            continue
    yield e
    e.close()


def _rtde(emu: Emulator) -> socket.socket:
    s = socket.create_connection((emu.settings.host, emu.ports()["rtde"]), timeout=2)
    s.sendall(p.package(p.REQUEST_PROTOCOL_VERSION, struct.pack(">H", 2)))
    assert p.read_package(s) == (p.REQUEST_PROTOCOL_VERSION, b"\x01")
    return s


def _dash(emu: Emulator) -> socket.socket:
    s = socket.create_connection((emu.settings.host, emu.ports()["dashboard"]), timeout=2)
    assert s.recv(100).startswith(b"Connected: Universal Robots Dashboard Server")
    return s


def _ask(s: socket.socket, line: str) -> str:
    s.sendall(line.encode() + b"\n")
    return s.makefile("rb").readline().decode().strip()


def test_rtde_version_outputs_and_a_data_stream(emu: Emulator) -> None:
    s = _rtde(emu)
    s.sendall(p.package(p.GET_URCONTROL_VERSION))
    kind, body = p.read_package(s)
    assert kind == p.GET_URCONTROL_VERSION and struct.unpack(">IIII", body)[0] == 5
    s.sendall(p.package(p.SETUP_OUTPUTS, struct.pack(">d", 50.0) + b"timestamp,robot_mode,no_such_field"))
    kind, body = p.read_package(s)
    assert body[0] == 0 and body[1:].decode().split(",") == ["DOUBLE", "INT32", "NOT_FOUND"]
    s.sendall(p.package(p.SETUP_OUTPUTS, struct.pack(">d", 50.0) + b"timestamp,actual_q,safety_status_bits"))
    kind, body = p.read_package(s)
    assert body[0] == 1 and body[1:] == b"DOUBLE,VECTOR6D,UINT32"
    s.sendall(p.package(p.START))
    assert p.read_package(s) == (p.START, b"\x01")
    kind, body = p.read_package(s)
    assert kind == p.DATA_PACKAGE and body[0] == 1
    ts, *q, bits = struct.unpack(">d6dI", body[1:])
    assert ts > 0 and len(q) == 6 and bits == 1  # normal
    s.close()


def test_an_input_another_client_holds_is_in_use(emu: Emulator) -> None:
    a, b = _rtde(emu), _rtde(emu)
    a.sendall(p.package(p.SETUP_INPUTS, b"input_int_register_5,tool_digital_output_mask,tool_digital_output"))
    assert p.read_package(a)[1] == b"\x01INT32,UINT8,UINT8"
    b.sendall(p.package(p.SETUP_INPUTS, b"input_int_register_5"))
    assert p.read_package(b)[1] == b"\x00IN_USE"
    a.sendall(p.package(p.DATA_PACKAGE, b"\x01" + struct.pack(">iBB", 7, 1, 1)))
    assert wait_for(lambda: emu.ctl.in_int[5] == 7 and emu.ctl.digital_out >> 16 & 1 == 1, 1.0)
    a.close()
    assert wait_for(lambda: "input_int_register_5" not in emu.claims, 1.0)
    b.close()


def test_dashboard_powers_the_arm_up_in_the_controllers_order(emu: Emulator) -> None:
    emu.command("reset")
    emu.ctl.power_off()
    d = _dash(emu)
    assert _ask(d, "robotmode") == "Robotmode: POWER_OFF"
    assert _ask(d, "brake release") == "Brake releasing"  # ignored while powered off
    assert wait_for(lambda: emu.ctl.robot_mode == p.POWER_OFF, 0.2)
    assert _ask(d, "power on") == "Powering on"
    assert wait_for(lambda: _ask(d, "robotmode") == "Robotmode: IDLE", 1.0)
    _ask(d, "brake release")
    assert wait_for(lambda: _ask(d, "robotmode") == "Robotmode: RUNNING", 1.0)
    assert _ask(d, "safetystatus") == "Safetystatus: NORMAL"
    assert _ask(d, "running") == "Program running: false"
    assert _ask(d, "frobnicate") == "could not understand: 'frobnicate'"
    d.close()


def test_a_protective_stop_unlocks_only_after_the_delay(emu: Emulator) -> None:
    emu.command("reset")
    d = _dash(emu)
    emu.command("protective_stop")
    assert _ask(d, "safetystatus") == "Safetystatus: PROTECTIVE_STOP"
    assert _ask(d, "unlock protective stop").startswith("Cannot unlock protective stop until 5s")
    assert wait_for(lambda: _ask(d, "unlock protective stop") == "Protective stop releasing", 1.0)
    assert _ask(d, "safetystatus") == "Safetystatus: NORMAL"
    d.close()


def test_only_ur_rtde_scripts_run_and_one_liners_act(emu: Emulator) -> None:
    emu.command("reset")
    s = socket.create_connection((emu.settings.host, emu.ports()["secondary"]), timeout=2)
    kind = struct.unpack(">iB", s.recv(5))[1]
    assert kind == 20  # the primary protocol's version message comes first
    s.sendall(b"def my_prog():\n  movej([0,0,0,0,0,0])\nend\n")
    assert wait_for(lambda: any(e.what == "program not emulated" for e in emu.ctl.events), 1.0)
    assert emu.ctl.program is None
    s.sendall(b"set_tool_digital_out(1, True)\n")
    assert wait_for(lambda: emu.ctl.digital_out >> 17 & 1 == 1, 1.0)
    s.sendall(b"protective_stop()\n")
    assert wait_for(lambda: emu.ctl.safety_mode == p.PROTECTIVE_STOP, 1.0)
    s.close()


def test_moves_take_time_proportional_to_distance(emu: Emulator) -> None:
    from drivers.cobots.ur.kinematics import Move

    ctl = emu.ctl
    start = ctl.arm.fk(ctl.q)
    short = Move(ctl.arm, "movel", ctl.q, [start[0], start[1], start[2] - 0.1, *start[3:]], 0.25, 100, 0.0)
    long = Move(ctl.arm, "movel", ctl.q, [start[0], start[1], start[2] - 0.3, *start[3:]], 0.25, 100, 0.0)
    assert short.profile.duration == pytest.approx(0.4, abs=0.01)
    assert long.profile.duration == pytest.approx(1.2, abs=0.01)
    assert ctl.arm.fk(long.q_at(10.0))[2] == pytest.approx(start[2] - 0.3, abs=1e-4)
