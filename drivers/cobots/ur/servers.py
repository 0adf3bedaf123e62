"""The emulated controller's TCP servers: RTDE (30004), dashboard (29999), script ports (30001-30003)."""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.controller import Controller, log
from drivers.cobots.ur.script import RtdeControlProgram, is_rtde_control_script, run_one_liner

MAX_FREQUENCY = 500.0


class Listener:
    """A TCP listener on one loopback port; each connection is handled in its own thread."""

    def __init__(self, host: str, port: int, handler: Callable[[socket.socket], None]) -> None:
        self.host, self.port, self.handler = host, port, handler
        self.sock: socket.socket | None = None
        self.clients: set[socket.socket] = set()
        self.lock = threading.Lock()

    def open(self) -> None:
        """Bind and start accepting."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((self.host, self.port))
        sock.listen(8)
        self.port = sock.getsockname()[1]
        self.sock = sock
        threading.Thread(target=self._accept, args=(sock,), daemon=True, name=f"ur-{self.port}").start()

    def _accept(self, sock: socket.socket) -> None:
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self.lock:
                self.clients.add(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            self.handler(conn)
        except (OSError, ConnectionError):
            pass
        except (struct.error, ValueError, IndexError, UnicodeDecodeError) as exc:
            log.warning("port %d: bad client data, connection closed: %r", self.port, exc)
        except Exception:  # an emulator bug must show, not silently drop the client
            log.exception("port %d: handler failed, connection closed", self.port)
        finally:
            with self.lock:
                self.clients.discard(conn)
            conn.close()

    def drop_clients(self) -> None:
        """Cut every open connection (the listener stays)."""
        with self.lock:
            clients = list(self.clients)
        for conn in clients:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()

    def close(self) -> None:
        """Stop listening and cut every connection."""
        if self.sock is not None:
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self.sock.close()
            self.sock = None
        self.drop_clients()


class RtdeSession:
    """One RTDE client connection: protocol negotiation, recipes, the output stream."""

    def __init__(self, ctl: Controller, claims: dict[str, RtdeSession], claims_lock: threading.Lock) -> None:
        self.ctl = ctl
        self.claims, self.claims_lock = claims, claims_lock
        self.version = 1
        self.inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        self.output: tuple[int, list[str], list[str], struct.Struct] | None = None
        self.frequency = MAX_FREQUENCY
        self.streaming = threading.Event()
        self.send_lock = threading.Lock()
        self.closed = threading.Event()

    def serve(self, conn: socket.socket) -> None:
        """Answer packages until the client goes; the stream runs in a second thread."""
        self.conn = conn
        threading.Thread(target=self._stream, daemon=True).start()
        try:
            while True:
                kind, payload = p.read_package(conn)
                self._handle(kind, payload)
        finally:
            self.closed.set()
            self.streaming.set()
            with self.claims_lock:
                for name in [n for n, s in self.claims.items() if s is self]:
                    del self.claims[name]

    def _send(self, data: bytes) -> None:
        with self.send_lock:
            self.conn.sendall(data)

    def _handle(self, kind: int, payload: bytes) -> None:
        if kind == p.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", payload[:2])
            ok = version in (1, 2)
            self.version = version if ok else self.version
            self._send(p.package(kind, bytes([1 if ok else 0])))
        elif kind == p.GET_URCONTROL_VERSION:
            self._send(p.package(kind, struct.pack(">IIII", *self.ctl.version)))
        elif kind == p.SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif kind == p.SETUP_INPUTS:
            self._setup_inputs(payload)
        elif kind == p.START:
            ok = self.output is not None or bool(self.inputs)
            self._send(p.package(kind, bytes([1 if ok else 0])))
            if ok:
                self.streaming.set()
        elif kind == p.PAUSE:
            self.streaming.clear()
            self._send(p.package(kind, bytes([1])))
        elif kind == p.DATA_PACKAGE:
            self._data(payload)
        else:
            self._send(p.text_message(f"unknown RTDE package type {kind}", level=0))

    def _setup_outputs(self, payload: bytes) -> None:
        if self.version >= 2:
            (freq,) = struct.unpack(">d", payload[:8])
            payload = payload[8:]
            self.frequency = min(max(freq, 1.0), MAX_FREQUENCY)
        names = [n for n in payload.decode().split(",") if n]
        types = [p.field_type(n, "output") for n in names]
        ok = names and "NOT_FOUND" not in types
        recipe = 1 if ok else 0
        if ok:
            self.output = (recipe, names, types, p.recipe_struct(types))
        body = ",".join(types).encode()
        self._send(p.package(p.SETUP_OUTPUTS, (bytes([recipe]) if self.version >= 2 else b"") + body))

    def _setup_inputs(self, payload: bytes) -> None:
        names = [n for n in payload.decode().split(",") if n]
        types = [p.field_type(n, "input") for n in names]
        with self.claims_lock:
            for i, n in enumerate(names):
                owner = self.claims.get(n)
                if owner is not None and owner is not self and types[i] != "NOT_FOUND":
                    types[i] = "IN_USE"
            ok = bool(names) and all(t not in ("NOT_FOUND", "IN_USE") for t in types)
            if ok:
                for n in names:
                    self.claims[n] = self
        recipe = 0
        if ok:
            recipe = len(self.inputs) + 1
            self.inputs[recipe] = (names, types, p.recipe_struct(types))
        self._send(p.package(p.SETUP_INPUTS, bytes([recipe]) + ",".join(types).encode()))

    def _data(self, payload: bytes) -> None:
        recipe = self.inputs.get(payload[0])
        if recipe is None:
            self._send(p.text_message(f"data package for unknown input recipe {payload[0]}", level=0))
            return
        if self.ctl.silent():
            return  # lost on the pulled cable: the controller never hears it
        names, types, st = recipe
        values = p.unflatten(st.unpack(payload[1 : 1 + st.size]), types)
        self.ctl.apply_inputs(dict(zip(names, values, strict=True)))

    def _stream(self) -> None:
        next_t = time.monotonic()
        while not self.closed.is_set():
            self.streaming.wait()
            if self.closed.is_set() or self.output is None:
                if self.output is None:
                    self.closed.wait(0.01)
                continue
            if self.ctl.silent():
                self.closed.wait(0.01)
                continue
            recipe, names, _types, st = self.output
            body = st.pack(*p.flatten(self.ctl.outputs(names)))
            try:
                self._send(p.package(p.DATA_PACKAGE, bytes([recipe]) + body))
            except OSError:
                return
            next_t += 1.0 / self.frequency
            delay = next_t - time.monotonic()
            if delay > 0:
                self.closed.wait(delay)
            else:
                next_t = time.monotonic()


def dashboard_answer(ctl: Controller, line: str) -> str | None:
    """The dashboard server's reply to one command line (None = close the connection)."""
    cmd = line.strip()
    low = cmd.lower()
    modes = p.ROBOT_MODES
    if low == "quit":
        return None
    if low == "robotmode":
        return f"Robotmode: {modes[ctl.robot_mode]}"
    if low == "safetymode":
        return f"Safetymode: {p.SAFETY_MODES[ctl.safety_mode]}"
    if low == "safetystatus":
        return f"Safetystatus: {p.SAFETY_MODES[ctl.safety_mode]}"
    if low == "programstate":
        state = "PLAYING" if ctl.runtime_state == p.PLAYING else "STOPPED"
        return f"{state} {ctl.program_name}"
    if low == "running":
        return f"Program running: {'true' if ctl.runtime_state == p.PLAYING else 'false'}"
    if low == "power on":
        ctl.power_on()
        return "Powering on"
    if low == "power off":
        ctl.power_off()
        return "Powering off"
    if low == "brake release":
        ctl.brake_release()
        return "Brake releasing"
    if low == "unlock protective stop":
        return ctl.unlock_protective_stop()
    if low == "close safety popup":
        return "closing safety popup"
    if low == "close popup":
        return "closing popup"
    if low == "stop":
        ctl.stop_program("dashboard stop")
        return "Stopped"
    if low == "pause":
        return "Failed to execute: pause" if ctl.program is None else "Pausing program"
    if low == "play":
        return "Failed to execute: play"
    if low == "polyscopeversion":
        v = ctl.version
        return f"URSoftware {v[0]}.{v[1]}.{v[2]}.{v[3]} (Jun 01 2024)"
    if low == "version":
        return "Version: {}.{}.{}.{}".format(*ctl.version)
    if low == "get serial number":
        return ctl.serial
    if low == "get robot model":
        return ctl.model.rstrip("e").upper()
    if low == "is in remote control":
        return "true" if ctl.remote_control else "false"
    if low == "get loaded program":
        return "No program loaded"
    if low == "isprogramsaved":
        return "false <none>"
    if low == "get operational mode":
        return "NONE"
    if low == "restart safety":
        ctl.restart_safety()
        return "Restarting safety"
    if low.startswith("load "):
        return f"File not found: {cmd[5:]}"
    if low.startswith("popup "):
        return "showing popup"
    if low.startswith("addtolog "):
        return "Added log message"
    if low.startswith("setuserrole "):
        return f"Setting user role: {cmd[12:]}"
    if low == "shutdown":
        return "Shutting down"
    return f"could not understand: '{cmd}'"


def serve_lines(conn: socket.socket, answer: Callable[[str], str | None]) -> None:
    """A line protocol: one answer line per command line; None ends the connection."""
    buf = b""
    while True:
        data = conn.recv(4096)
        if not data:
            return
        buf += data
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            reply = answer(line.decode(errors="replace"))
            if reply is None:
                return
            conn.sendall(reply.encode() + b"\n")


def serve_dashboard(ctl: Controller, conn: socket.socket) -> None:
    """The dashboard server: a greeting, then one answer line per command line."""
    conn.sendall(b"Connected: Universal Robots Dashboard Server\n")

    def answer(line: str) -> str | None:
        while ctl.silent():  # TCP delivers the command once the cable is back
            time.sleep(0.01)
        reply = dashboard_answer(ctl, line)
        if reply is None:
            conn.sendall(b"Disconnected\n")
        return reply

    serve_lines(conn, answer)


def _version_message(ctl: Controller) -> bytes:
    """The primary protocol's VERSION robot message, sent when a client connects."""
    name = b"URControl"
    body = struct.pack(">QbB", int(time.time() * 1000), -2, 3) + bytes([len(name)]) + name
    body += struct.pack(">BBii", ctl.version[0], ctl.version[1], ctl.version[2], ctl.version[3])
    body += b"01-06-2024, 12:00:00"
    return struct.pack(">iB", 5 + len(body), 20) + body


def _robot_mode_package(ctl: Controller) -> bytes:
    """A primary ROBOT_STATE package holding Robot Mode Data (sub-package 0)."""
    with ctl.lock:
        flags = (
            True, True, ctl.robot_mode in (p.POWER_ON, p.IDLE, p.RUNNING),
            ctl.safety_mode in (p.SYSTEM_EMERGENCY_STOP, p.ROBOT_EMERGENCY_STOP),
            ctl.safety_mode == p.PROTECTIVE_STOP, ctl.runtime_state == p.PLAYING, False,
        )
        sub = struct.pack(">QBBBBBBBBBddd", int(time.time() * 1e6), *flags, ctl.robot_mode, 0,
                          ctl.speed_fraction, ctl.speed_fraction, 1.0)
    sub = struct.pack(">iB", 5 + len(sub), 0) + sub
    return struct.pack(">iB", 5 + len(sub), 16) + sub


def serve_script(ctl: Controller, conn: socket.socket, primary: bool) -> None:
    """A script port: programs (def/sec ... end) and one-line statements are run as they arrive."""
    if primary:
        conn.sendall(_version_message(ctl))
        threading.Thread(target=_primary_stream, args=(ctl, conn), daemon=True).start()
    buf = ""
    program: list[str] | None = None
    while True:
        data = conn.recv(65536)
        if not data:
            return
        buf += data.decode(errors="replace")
        while "\n" in buf:
            line, buf = buf.split("\n", 1)
            if program is None:
                if line.startswith(("def ", "sec ")):
                    program = [line]
                elif line.strip() and not run_one_liner(ctl, line):
                    ctl.note("script", f"statement not emulated: {line.strip()[:80]}")
                continue
            program.append(line)
            if line.rstrip() == "end":
                _run(ctl, "\n".join(program) + "\n")
                program = None


def _run(ctl: Controller, source: str) -> None:
    name = source.split("(", 1)[0].split()[-1]
    if is_rtde_control_script(source):
        ctl.run_program(RtdeControlProgram(ctl, source), name)
    else:
        ctl.note("program not emulated", f"{name}: only ur-rtde's control script runs here")


def _primary_stream(ctl: Controller, conn: socket.socket) -> None:
    """Robot state at 10 Hz on the primary/secondary ports (dropped when the client stops reading)."""
    try:
        while True:
            if not ctl.silent():
                conn.sendall(_robot_mode_package(ctl))
            time.sleep(0.1)
    except OSError:
        return


def handler_for(ctl: Controller, kind: str, claims: dict[str, Any], claims_lock: threading.Lock) -> Callable[[socket.socket], None]:
    """The connection handler of one port kind: rtde, dashboard, primary, secondary, realtime."""
    if kind == "rtde":
        return lambda conn: RtdeSession(ctl, claims, claims_lock).serve(conn)
    if kind == "dashboard":
        return lambda conn: serve_dashboard(ctl, conn)
    return lambda conn: serve_script(ctl, conn, primary=kind in ("primary", "secondary"))
