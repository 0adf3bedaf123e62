"""ur-rtde in its own process per robot, behind the URLink interface.

ur-rtde's C++ threads reconnect by themselves after a lost link, and an object that is
closed while they do can crash the whole process (SIGSEGV, or std::terminate); its
constructors also hold the GIL for 0.1-0.5 s. So each robot's URLink lives in a child
process (`python -m drivers.cobots.ur.linkproc FD PID HOST ROBOT`) that the driver calls over a socket
pair: a crash or a hang there costs that robot's link (the driver sees a RuntimeError,
reports the robot lost and connects a fresh child on reset), never the service. The child
stops the arm and leaves within a few tenths of a second when the box goes (its end of the
pair reads EOF, or its parent is gone); the controller's RTDE watchdog stops the arm too.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from appliance.execution.driver import CobotError
from appliance.execution.settings import URSettings
from drivers.cobots.ur.link import Snapshot, grip_confirmed

ROOT = Path(__file__).resolve().parents[3]
CALL_TIMEOUT_S = 3.0  # ur-rtde busy-waits up to ~3 s for an answer on a dead link
CLOSE_WAIT_S = 1.5
EXIT_WITHIN_S = 0.3  # an orphaned link process (the box died) is gone this soon
FRESH_S = 0.005  # one worker round reads the link state once (one call to the child)


def _pack(exc: BaseException) -> tuple[str, str, dict[str, Any]]:
    """An exception as picklable parts (CobotErrors take keyword-less constructor arguments)."""
    return type(exc).__module__, type(exc).__qualname__, {**vars(exc), "args": exc.args}


def _unpack(parts: tuple[str, str, dict[str, Any]]) -> BaseException:
    module, name, state = parts
    cls: Any = getattr(sys.modules.get(module), name, None)
    if not (isinstance(cls, type) and issubclass(cls, CobotError)):
        return RuntimeError(" ".join(str(a) for a in state.get("args", ())) or name)
    exc = cls.__new__(cls)
    exc.args = tuple(state.pop("args", ()))
    vars(exc).update(state)
    return exc


class LinkProcess:
    """The URLink calls the driver's worker makes, each answered by the robot's child process."""

    def __init__(self, robot: str, host: str, settings: URSettings) -> None:
        self.robot, self.host, self.s = robot, host, settings
        self.identity: dict[str, Any] = {}
        ours, theirs = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "drivers.cobots.ur.linkproc", str(theirs.fileno()),
             str(os.getpid()), host, robot],
            pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL,
            start_new_session=True)  # a Ctrl-C for the service is not one for the link
        theirs.close()
        self.conn = Connection(ours.detach())
        self.conn.send((robot, host, settings.model_dump()))
        self._state: tuple[float, bool, Snapshot | None] = (-1.0, False, None)

    def _call(self, method: str, *args: Any, timeout_s: float = CALL_TIMEOUT_S) -> Any:
        """Run one URLink method in the child; RuntimeError when it died or hangs."""
        try:
            self.conn.send((method, args))
            if not self.conn.poll(timeout_s):
                self._kill()
                raise RuntimeError(f"ur-rtde link to {self.host} hangs in {method} (process ended)")
            ok, value = self.conn.recv()
        except (EOFError, OSError) as exc:
            self._kill()
            raise RuntimeError(f"ur-rtde link process for {self.host} ended "
                               f"(exit {self.proc.poll()}): {exc or type(exc).__name__}") from None
        if not ok:
            raise _unpack(value)
        return value

    def _kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.conn.close()

    # -- the URLink interface ----------------------------------------------------------
    def open(self, timeout_s: float, power: bool = False) -> None:
        """Connect in the child (dashboard, RTDE, control script; `power`: power up first)."""
        try:
            self.identity = self._call("open", timeout_s, power, timeout_s=timeout_s + CALL_TIMEOUT_S)
        except CobotError:
            self.close()
            raise

    def recover(self, error: CobotError | None, timeout_s: float) -> None:
        """Clear a recoverable stop in the child (unlock, restart safety, script)."""
        self._call("recover", None, timeout_s, timeout_s=timeout_s + CALL_TIMEOUT_S)

    def _fresh(self) -> tuple[bool, Snapshot | None]:
        at, up, snap = self._state
        if time.monotonic() - at > FRESH_S:
            up, snap = self._call("state")
            self._state = (time.monotonic(), up, snap)
        return up, snap

    def connected(self) -> bool:
        """All RTDE links up (False once the child is gone)."""
        return self.proc.poll() is None and self._fresh()[0]

    def snapshot(self) -> Snapshot:
        """The controller's last reported state."""
        up, snap = self._fresh()
        if snap is None:
            raise RuntimeError(f"RTDE link to {self.host} is down")
        return snap

    def kick(self) -> None:
        """Feed the controller's RTDE watchdog."""
        self._call("kick")

    def move(self, kind: str, pose: list[float]) -> tuple[bool, int]:
        """Start an async moveJ (IK) / moveL."""
        ok, before = self._call("move", kind, pose)
        return bool(ok), int(before)

    def move_done(self, before: int) -> bool:
        """The async move started after operation `before` has finished."""
        return bool(self._call("move_done", before))

    def stop(self) -> None:
        """Decelerate the arm to standstill (stopL)."""
        self._call("stop")

    def grip(self, closed: bool) -> None:
        """Switch the gripper's digital output."""
        self._call("grip", closed)

    def grip_confirmed(self, snap: Snapshot, closed: bool) -> bool:
        """The gripper's input reads the commanded state (no call: it is the snapshot's bits)."""
        return grip_confirmed(self.s, snap, closed)

    def close(self) -> None:
        """Stop the script and leave (the child exits; killed if it does not within 1.5 s)."""
        if self.proc.poll() is None and not self.conn.closed:
            try:
                self._call("close", timeout_s=CLOSE_WAIT_S)
            except RuntimeError:
                pass
        if not self.conn.closed:
            self._kill()


def _leave(link: Any) -> None:
    """The box is gone: stop the arm now (the controller's watchdog would, a period later),
    but never linger on a dead link (a restarted box needs the RTDE inputs free)."""
    def stop() -> None:
        try:
            link.stop()
        except RuntimeError:
            pass

    stopping = threading.Thread(target=stop, daemon=True)
    stopping.start()
    stopping.join(EXIT_WITHIN_S)
    os._exit(0)


def _watch(parent: int, link: Any) -> None:
    """Leave when the box process is gone, even while a ur-rtde call blocks the main thread."""
    while os.getppid() == parent:
        time.sleep(0.05)
    _leave(link)


def serve(fd: int, parent: int) -> None:
    """The child: one URLink, one call at a time, until told to close or the box goes."""
    from drivers.cobots.ur.link import URLink

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    robot, host, settings = conn.recv()
    link = URLink(robot, host, URSettings.model_validate(settings))
    threading.Thread(target=_watch, args=(parent, link), daemon=True).start()
    while True:
        try:
            method, args = conn.recv()
        except (EOFError, OSError):
            _leave(link)
        reply: tuple[bool, Any]
        try:
            if method == "state":  # connected, and the state when it is
                up = link.connected()
                value: Any = (up, link.snapshot() if up else None)
            else:
                value = getattr(link, method)(*args)
            reply = (True, link.identity if method == "open" else value)
        except Exception as exc:  # noqa: BLE001 - every failure goes back to the driver
            reply = (False, _pack(exc))
        try:
            conn.send(reply)
        except OSError:
            _leave(link)
        if method == "close":
            break
    os._exit(0)  # no ur-rtde destructors: they sleep holding the GIL or abort


if __name__ == "__main__":  # FD PARENT_PID [HOST ROBOT: for ps]
    serve(int(sys.argv[1]), int(sys.argv[2]))
