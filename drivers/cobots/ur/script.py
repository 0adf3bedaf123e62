"""ur-rtde's control script (rtde_control.script) as the controller runs it, and URScript one-liners.

RTDEControlInterface uploads the script to port 30003 and then talks to it only through RTDE
registers: the command id in input_int_register_0, its arguments in input_double_register_0..
and input_int_register_1.., the script's answer in output_int_register_0 (1 ready, 2 done with
the command) and the async progress word in output_int_register_2. This class reproduces the
script's main loop and process_cmd() command by command (register offset 0 or 24).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.controller import Controller, Watchdog
from drivers.cobots.ur.kinematics import IKError, Move, matrix_to_pose, pose_to_matrix

REALTIME = {24, 11, 9, 10, 6, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
READY, DONE = 1, 2
_OFFSET = re.compile(r"# int register offset\n\s*(\d+)")
_PATH = re.compile(r"^\s*(movej|movel|movep)\((p?)\[([^\]]*)\]\s*,\s*a=([\d.eE+-]+)\s*,\s*v=([\d.eE+-]+)", re.M)


def is_rtde_control_script(source: str) -> bool:
    """True for ur-rtde's control script (any version: its command loop is recognisable)."""
    return "def rtde_cmd():" in source and "def process_cmd(cmd):" in source


class RtdeControlProgram:
    """The rtde_control program: one main loop step per controller cycle or RTDE input."""

    def __init__(self, ctl: Controller, source: str) -> None:
        self.ctl = ctl
        m = _OFFSET.search(source)
        self.off = int(m.group(1)) if m else 0
        self.path = [
            ("movej" if kind == "movej" else "movel", [float(v) for v in values.split(",")], float(a), float(v))
            for kind, _, values, a, v in _PATH.findall(source.split("# inject move path\n", 1)[-1])
            if values.count(",") == 5
        ]
        self.executing = False
        self.blocked: Any = None  # the sync motion or stop the main loop waits for
        self.async_move: Move | None = None
        self.async_stop = False
        self.path_queue: list[tuple[str, list[float], float, float]] = []
        self.path_index = 0
        self.stop_type = 0
        self.wr_count = 0
        self.op_id = 0
        self.unsupported: set[int] = set()

    # -- registers ------------------------------------------------------------------
    def _in_int(self, i: int) -> int:
        return self.ctl.in_int[i + self.off]

    def _in_double(self, i: int) -> float:
        return self.ctl.in_double[i + self.off]

    def _vector(self, i: int) -> list[float]:
        return [self._in_double(i + k) for k in range(6)]

    def _out_int(self, i: int, value: int) -> None:
        self.ctl.out_int[i + self.off] = value

    def _out_vector(self, values: list[float]) -> None:
        for k, v in enumerate(values):
            self.ctl.out_double[k + self.off] = float(v)

    def _async_progress(self, value: int) -> None:
        """write_async_progress_register(): op id, write count, running bit, progress."""
        self.wr_count = 0 if self.wr_count + 1 > 127 else self.wr_count + 1
        if value == 0:
            self.op_id = 0 if self.op_id + 1 > 127 else self.op_id + 1
        reg = self.wr_count * 65536 + self.op_id * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self._out_int(2, reg)

    # -- main loop ------------------------------------------------------------------
    def start(self, now: float) -> None:
        """Program start: reset the async progress, signal ready."""
        self._async_progress(-1)
        self._out_int(0, READY)

    def step(self, now: float) -> None:
        """One pass of the script's `while keep_running` loop."""
        ctl = self.ctl
        self._advance_async(now)
        if self.blocked is not None:
            if not self._settled(self.blocked, now):
                return
            self.blocked = None
            if self.path_queue:
                self._next_path_move(asynchronous=False)
                return
            self._out_int(0, DONE)
        cmd = self._in_int(0)
        if cmd in REALTIME:
            self._process(cmd)
            if ctl.program is self:
                self._out_int(0, READY)
        elif cmd == 0:
            self.executing = False
            self._out_int(0, READY)
        elif not self.executing:
            self.executing = True
            self._process(cmd)

    def _settled(self, what: Any, now: float) -> bool:
        """The sync stop ('stop') or motion `what` is over (or was replaced)."""
        move = self.ctl.move
        if what == "stop":
            return move is None or move.profile.done(now)
        return move is not what or move is None or bool(move.profile.done(now))

    def _advance_async(self, now: float) -> None:
        if self.async_move is not None and self._settled(self.async_move, now):
            if self.path_queue and self.ctl.move is self.async_move:
                self._next_path_move(asynchronous=True)
            else:
                self.async_move = None
                self._async_progress(-1)
        if self.async_stop and self._settled("stop", now):
            self.async_stop = False
            self._async_progress(-1)

    def _kill_async_move(self) -> None:
        """stop_async_move(): the move thread is killed and reports finished."""
        if self.async_move is not None:
            self.async_move = None
            self.path_queue = []
            self._async_progress(-1)

    def _move(self, kind: str, target: list[float], v: float, a: float, asynchronous: bool) -> None:
        self._kill_async_move()
        move = self.ctl.start_move(kind, target, v, a)
        if asynchronous:
            self.async_move = move
            self._async_progress(0)
        else:
            self.blocked = move

    def _next_path_move(self, asynchronous: bool) -> None:
        kind, target, a, v = self.path_queue.pop(0)
        if asynchronous:
            self._async_progress(self.path_index)
        self.path_index += 1
        move = self.ctl.start_move(kind, target, v, a)
        if asynchronous:
            self.async_move = move
        else:
            self.blocked = move

    def _fail(self, message: str) -> None:
        """A runtime error in the script: the controller stops the program."""
        self.ctl.note("runtime error", message)
        self.ctl.stop_program(f"runtime error: {message}")

    # -- process_cmd ----------------------------------------------------------------
    def _process(self, cmd: int) -> None:
        ctl, arm = self.ctl, self.ctl.arm
        q_now = ctl.joints()
        asynchronous = self._in_int(1) == 1
        try:
            if cmd in (1, 2, 3, 4):
                target = self._vector(0)
                v, a = self._in_double(6), self._in_double(7)
                kind = "movej" if cmd in (1, 2) else "movel"
                if cmd == 2 and ctl.reach_any and (ctl.free_tcp is not None or not _reachable(ctl, target, q_now)):
                    kind = "movel"  # the demo twin ignores reach: straight to the pose
                elif cmd == 2:
                    target = list(arm.ik(target, q_now))
                if cmd == 4:
                    target = arm.fk(target)
                self._move(kind, target, v, a, asynchronous)
            elif cmd in (33, 34):
                self._stop(cmd, asynchronous)
            elif cmd in (15, 16, 42, 7):
                ctl.stop_motion(self._in_double(0) if cmd in (15, 16) else None)
            elif cmd == 45:
                self._kill_async_move()
                self.path_queue, self.path_index = list(self.path), 0
                if self.path_queue:
                    self._next_path_move(asynchronous)
                    if asynchronous:
                        self._async_progress(0)
            elif cmd == 35:
                ctl.watchdogs.append(
                    Watchdog(f"input_int_register_{self.off}", self._in_double(0), "stop", ctl.clock())
                )
                ctl.note("watchdog set", f"{self._in_double(0):g} Hz on input_int_register_{self.off}")
            elif cmd == 31:
                ctl.protective_stop("protective_stop() from the control script")
                return
            elif cmd == 255:
                ctl.stop_program("stopScript")
                return
            else:
                self._query(cmd, q_now)
        except IKError as exc:
            self._fail(str(exc))
            return
        if ctl.program is self and self.blocked is None and cmd not in REALTIME:
            self._out_int(0, DONE)

    def _stop(self, cmd: int, asynchronous: bool) -> None:
        """exec_stopl_stopj(): kill the move thread, then stop (sync or in a stop thread)."""
        decel = self._in_double(0)
        self._kill_async_move()
        if asynchronous:
            self.stop_type = 1
            self.ctl.stop_motion(decel, "l")
            self.async_stop = True
            self._async_progress(0)
        else:
            self.ctl.stop_motion(decel, "j" if self.stop_type == 0 else "l")
            self.blocked = "stop"

    def _query(self, cmd: int, q_now: np.ndarray) -> None:
        """Commands that set something or answer in the output registers."""
        ctl, arm = self.ctl, self.ctl.arm
        if cmd == 17:
            ctl.payload = self._in_double(0)
        elif cmd == 29:
            arm.tcp = pose_to_matrix(self._vector(0))
        elif cmd == 40:
            self._out_vector(matrix_to_pose(arm.tcp))
        elif cmd == 43:
            self._out_vector(arm.fk(q_now))
        elif cmd == 44:
            saved = arm.tcp
            arm.tcp = pose_to_matrix(self._vector(6))
            self._out_vector(arm.fk(self._vector(0)))
            arm.tcp = saved
        elif cmd in (30, 46):
            near = self._vector(6) if cmd == 30 else list(q_now)
            self._out_vector(list(arm.ik(self._vector(0), near)))
        elif cmd == 47:
            self._out_int(1, 0 if ctl.moving() else 1)
        elif cmd in (36, 60, 61):
            self._out_int(1, 1 if _reachable(ctl, self._vector(0), q_now) else 0)
        elif cmd == 37:
            self._out_int(1, 1)
        elif cmd == 39:
            self._out_vector(matrix_to_pose(pose_to_matrix(self._vector(0)) @ pose_to_matrix(self._vector(6))))
        elif cmd == 58:
            self._out_vector(matrix_to_pose(arm.frames(q_now)[-1]))
        elif cmd == 26:
            ctl.out_double[self.off] = 0.002
        elif cmd == 38:
            self._out_vector([0.0] * 6)
        elif cmd in (18, 19, 8, 20, 21, 59):
            ctl.note("script", f"command {cmd} accepted (no effect in the emulator)")
        elif cmd not in self.unsupported:
            self.unsupported.add(cmd)
            ctl.note("script", f"command {cmd} is not emulated")


def _reachable(ctl: Controller, pose: list[float], q_now: np.ndarray) -> bool:
    try:
        ctl.arm.ik(pose, q_now)
        return True
    except IKError:
        return False


_ONE_LINERS = {
    "protective_stop": re.compile(r"^\s*protective_stop\(\s*\)\s*$"),
    "stop": re.compile(r"^\s*(stopj|stopl)\(\s*([\d.eE+-]*)\s*\)\s*$"),
    "tool_out": re.compile(r"^\s*set_(tool|standard)_digital_out\(\s*(\d+)\s*,\s*(True|False)\s*\)\s*$"),
}


def run_one_liner(ctl: Controller, line: str) -> bool:
    """A URScript statement sent outside a program (primary/secondary ports); False if unknown."""
    if _ONE_LINERS["protective_stop"].match(line):
        ctl.protective_stop("protective_stop() sent to a script port")
        return True
    if m := _ONE_LINERS["stop"].match(line):
        ctl.stop_program(f"{m.group(1)}() sent to a script port")
        ctl.stop_motion(float(m.group(2)) if m.group(2) else None, m.group(1)[-1])
        return True
    if m := _ONE_LINERS["tool_out"].match(line):
        shift = 16 if m.group(1) == "tool" else 0
        ctl.apply_inputs({
            f"{'tool' if shift else 'standard'}_digital_output_mask": 1 << int(m.group(2)),
            f"{'tool' if shift else 'standard'}_digital_output": (1 << int(m.group(2))) if m.group(3) == "True" else 0,
        })
        return True
    return False


def state_runtime_name(ctl: Controller) -> str:
    """The dashboard's programState answer: 'PLAYING name' / 'STOPPED name'."""
    state = "PLAYING" if ctl.runtime_state == p.PLAYING else "STOPPED"
    return f"{state} {ctl.program_name}"
