"""A UR e-Series controller emulator (virtual twin) on loopback; run it as its own process.

    python -m drivers.cobots.ur.emulator --host 127.0.0.2 [--port-base 0] [--model UR10e]

serves the dashboard server (29999), the primary/secondary/realtime script ports (30001-30003)
and RTDE (30004) at `--host`, each port shifted by `--port-base`. ur-rtde connects to the fixed
port numbers, so two emulators for ur-rtde differ by address (127.0.0.2, 127.0.0.3, ...), all
loopback. The twin's own control port (default 30010) takes one command per line and answers
one JSON line: `state`, `protective_stop`, `estop`, `estop system`, `estop release`,
`drop [seconds]` (cut every connection and refuse new ones), `silence seconds` (a cable
pulled: nothing sent, client data lost, connections stay open), `remote on|off`, `fault`,
`reset` (back to the start state: powered, home pose; for test rigs).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.controller import Controller, Timing
from drivers.cobots.ur.kinematics import DH, HOME_Q
from drivers.cobots.ur.servers import Listener, handler_for, serve_lines

PORTS = {"dashboard": 29999, "primary": 30001, "secondary": 30002, "realtime": 30003, "rtde": 30004}
CONTROL_PORT = 30010
TICK_S = 0.004


@dataclass
class EmulatorSettings:
    """Where the twin listens and which arm it is."""

    host: str = "127.0.0.2"
    port_base: int = 0
    control_port: int = CONTROL_PORT
    model: str = "UR10e"
    serial: str = "20235500001"
    unlock_delay_s: float = 5.0
    power_on_s: float = 0.3
    brake_release_s: float = 0.3
    home_q: tuple[float, ...] = HOME_Q
    reach_any: bool = False
    powered: bool = False


class Emulator:
    """Controller + servers + the controller cycle thread; `start()` binds, `close()` ends."""

    def __init__(self, settings: EmulatorSettings | None = None) -> None:
        self.settings = s = settings or EmulatorSettings()
        if not s.host.startswith("127."):
            raise ValueError(f"the emulator listens on loopback only, not {s.host}")
        timing = Timing(unlock_delay_s=s.unlock_delay_s, power_on_s=s.power_on_s,
                        brake_release_s=s.brake_release_s)
        self.ctl = Controller(model=s.model, serial=s.serial, timing=timing, home_q=tuple(s.home_q),
                              reach_any=s.reach_any)
        if s.powered:
            self.ctl.robot_mode = p.RUNNING
        self.claims: dict[str, Any] = {}
        self.claims_lock = threading.Lock()
        self.listeners = {
            kind: Listener(s.host, port + s.port_base if port else 0,
                           handler_for(self.ctl, kind, self.claims, self.claims_lock))
            for kind, port in PORTS.items()
        }
        self.control = Listener(s.host, s.control_port, self._serve_control)
        self.stopped = threading.Event()
        self.refusing_until = 0.0

    def start(self) -> Emulator:
        """Bind every port and start the controller cycle."""
        for listener in self.listeners.values():
            listener.open()
        self.control.open()
        threading.Thread(target=self._cycle, daemon=True, name="ur-cycle").start()
        return self

    def ports(self) -> dict[str, int]:
        """The bound ports by kind (control included)."""
        out = {kind: lst.port for kind, lst in self.listeners.items()}
        out["control"] = self.control.port
        return out

    def _cycle(self) -> None:
        while not self.stopped.wait(TICK_S):
            self.ctl.tick()
            if self.refusing_until and self.ctl.clock() >= self.refusing_until:
                self.refusing_until = 0.0
                for listener in self.listeners.values():
                    listener.open()
                self.ctl.note("network", "accepting connections again")

    def drop(self, seconds: float = 0.0) -> None:
        """Cut every client connection; with seconds > 0, refuse new ones that long."""
        self.ctl.note("network", f"dropping every connection ({seconds:g} s)")
        for listener in self.listeners.values():
            if seconds > 0:
                listener.close()
            else:
                listener.drop_clients()
        if seconds > 0:
            self.refusing_until = self.ctl.clock() + seconds

    def command(self, line: str) -> dict[str, Any]:
        """One control-port command; the answer is JSON-ready."""
        words = line.split()
        ctl = self.ctl
        if not words or words[0] == "state":
            return ctl.state()
        head, rest = words[0], words[1:]
        if head == "protective_stop":
            ctl.protective_stop("external protective stop input")
        elif head == "estop":
            if rest[:1] == ["release"]:
                ctl.release_emergency_stop()
            else:
                ctl.emergency_stop(system=rest[:1] == ["system"])
        elif head == "drop":
            self.drop(float(rest[0]) if rest else 0.0)
        elif head == "silence":
            ctl.silence(float(rest[0]))
        elif head == "reset":
            self.ctl.reset_twin()
            if self.refusing_until:
                self.refusing_until = 0.0
                for listener in self.listeners.values():
                    listener.open()
        elif head == "remote":
            ctl.remote_control = rest[:1] != ["off"]
        elif head == "fault":
            with ctl.lock:
                ctl.safety_mode = p.FAULT
                ctl.halt_now("joint fault")
        else:
            return {"error": f"unknown command {head!r}"}
        return ctl.state()

    def _serve_control(self, conn: socket.socket) -> None:
        def answer(line: str) -> str:
            try:
                return json.dumps(self.command(line.strip()))
            except (ValueError, IndexError) as exc:
                return json.dumps({"error": str(exc)})

        serve_lines(conn, answer)

    def close(self) -> None:
        """Stop the cycle and close every port."""
        self.stopped.set()
        for listener in [*self.listeners.values(), self.control]:
            listener.close()


class ControlClient:
    """A client of the twin's control port (for tests and the bench)."""

    def __init__(self, host: str, port: int = CONTROL_PORT, timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.file = self.sock.makefile("rwb")

    def __call__(self, command: str) -> dict[str, Any]:
        """Send one command; its JSON answer."""
        self.file.write(command.encode() + b"\n")
        self.file.flush()
        return dict(json.loads(self.file.readline()))

    def close(self) -> None:
        """Close the connection."""
        self.file.close()
        self.sock.close()


def _watch_parent(parent: int, grace_s: float, done: threading.Event) -> None:
    """Set `done` grace_s seconds after the parent process has gone (a twin never outlives its box)."""
    while os.getppid() == parent:
        time.sleep(0.5)
    time.sleep(grace_s)
    done.set()


def main(argv: list[str] | None = None) -> int:
    """Run one emulator until SIGTERM/SIGINT; prints 'ready <host> <ports json>' when bound."""
    ap = argparse.ArgumentParser(prog="python -m drivers.cobots.ur.emulator", description=__doc__.split("\n")[0])
    ap.add_argument("--host", default="127.0.0.2", help="loopback address to listen on")
    ap.add_argument("--port-base", type=int, default=0, help="added to every standard port")
    ap.add_argument("--control-port", type=int, default=CONTROL_PORT, help="the twin's control port")
    ap.add_argument("--model", default="UR10e", choices=sorted(DH))
    ap.add_argument("--serial", default="20235500001")
    ap.add_argument("--unlock-delay", type=float, default=5.0, help="protective stop unlock delay, s")
    ap.add_argument("--home-q", type=float, nargs=6, default=list(HOME_Q), help="joint positions at start, rad")
    ap.add_argument("--reach-any", action="store_true",
                    help="demo twin: reach poses beyond the arm (TCP moves, joints stay)")
    ap.add_argument("--exit-with-parent", type=float, default=None, metavar="S",
                    help="exit S seconds after the process that started this one is gone")
    ap.add_argument("--powered", action="store_true", help="start powered on with brakes released")
    ap.add_argument("--log", action="store_true", help="log controller events to stderr")
    args = ap.parse_args(argv)
    if args.log:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    settings = EmulatorSettings(
        host=args.host, port_base=args.port_base, control_port=args.control_port,
        model=args.model, serial=args.serial, unlock_delay_s=args.unlock_delay,
        home_q=tuple(args.home_q), reach_any=args.reach_any, powered=args.powered,
    )
    try:
        emu = Emulator(settings).start()
    except (OSError, ValueError) as exc:
        print(f"ur emulator: cannot listen on {args.host}: {exc}", file=sys.stderr)
        return 2
    done = threading.Event()
    if args.exit_with_parent is not None:
        threading.Thread(target=_watch_parent, args=(os.getppid(), args.exit_with_parent, done),
                         daemon=True).start()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    print(f"ready {args.host} {json.dumps(emu.ports())}", flush=True)
    done.wait()
    emu.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
