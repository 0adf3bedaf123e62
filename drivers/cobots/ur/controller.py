"""The emulated UR controller: robot and safety modes, motion, I/O, RTDE registers, watchdogs."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.kinematics import HOME_Q, Arm, IKError, Move

log = logging.getLogger("framewright.ur_emulator")


@dataclass
class Timing:
    """How long the emulated controller takes for things a real one takes time for (seconds)."""

    power_on_s: float = 0.3
    brake_release_s: float = 0.3
    unlock_delay_s: float = 5.0  # UR refuses to unlock a protective stop sooner than 5 s after it
    gripper_s: float = 0.2
    stop_decel_l: float = 3.0  # m/s^2, a category 2 stop along the path
    stop_decel_j: float = 6.0  # rad/s^2


@dataclass
class Watchdog:
    """rtde_set_watchdog(variable, min_frequency, action) as the controller keeps it."""

    variable: str
    min_frequency: float
    action: str
    armed_at: float


@dataclass
class Event:
    """One thing the controller did, for the twin's log (`state` on the control port)."""

    t: float
    what: str
    detail: str = ""


@dataclass
class Controller:
    """One UR e-Series controller and its arm; every method takes the lock."""

    model: str = "UR10e"
    serial: str = "20235500001"
    version: tuple[int, int, int, int] = (5, 15, 2, 118000)
    timing: Timing = field(default_factory=Timing)
    remote_control: bool = True
    reach_any: bool = False  # demo twin: a pose out of the arm's reach is reached anyway
    home_q: tuple[float, ...] = HOME_Q
    clock: Callable[[], float] = time.monotonic

    def __post_init__(self) -> None:
        self.lock = threading.RLock()
        self.arm = Arm(self.model)
        self.q = np.array(self.home_q, float)
        self.robot_mode = p.POWER_OFF
        self.safety_mode = p.NORMAL
        self.pending_mode: tuple[float, int] | None = None
        self.pstop_at: float | None = None
        self.runtime_state = p.STOPPED
        self.program: Any = None  # the running program (script.RtdeControlProgram)
        self.program_name = "<none>"
        self.move: Move | None = None
        self.digital_out = 0  # bits 0-7 standard, 8-15 configurable, 16-17 tool
        self.tool_changed_at = 0.0
        self.speed_fraction = 1.0
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.input_updates: dict[str, float] = {}
        self.watchdogs: list[Watchdog] = []
        self.payload = 0.0
        self.last_target: list[float] | None = None
        self.free_tcp: list[float] | None = None  # where a free move left the TCP
        self.events: list[Event] = []
        self.silent_until = 0.0  # a cable pulled: nothing in or out on the network until then
        self.started = self.clock()
        self._cache: tuple[float, np.ndarray] | None = None

    # -- bookkeeping --------------------------------------------------------------
    def note(self, what: str, detail: str = "") -> None:
        """Record an event in the twin's log (the last 200 are kept)."""
        self.events.append(Event(round(self.clock() - self.started, 4), what, detail))
        del self.events[:-200]
        log.info("%s %s %s", self.serial, what, detail)

    def silence(self, seconds: float) -> None:
        """Go quiet on every port for `seconds` without closing a connection (a cable pulled)."""
        self.silent_until = self.clock() + seconds
        self.note("network", f"silent for {seconds:g} s (connections stay open)")

    def silent(self) -> bool:
        """Whether the network is cut now (nothing sent, client data lost)."""
        return self.clock() < self.silent_until

    def ready_for_motion(self) -> bool:
        """Powered, brakes released and no safety stop: a program may move the arm."""
        return self.robot_mode == p.RUNNING and self.safety_mode == p.NORMAL

    # -- time ---------------------------------------------------------------------
    def tick(self) -> None:
        """Advance what happens by itself: mode changes, motion end, watchdogs, the program."""
        with self.lock:
            now = self.clock()
            if self.pending_mode is not None and now >= self.pending_mode[0]:
                self.robot_mode = self.pending_mode[1]
                self.pending_mode = None
                self.note("robot_mode", p.ROBOT_MODES[self.robot_mode])
            if self.move is not None and self.move.profile.done(now):
                self._settle(now)
            for wd in list(self.watchdogs):
                last = max(self.input_updates.get(wd.variable, 0.0), wd.armed_at)
                if now - last > 1.0 / wd.min_frequency and wd.action != "ignore":
                    self.note("watchdog", f"{wd.variable} not updated for {now - last:.3f} s: {wd.action}")
                    self.stop_program(f"RTDE watchdog on {wd.variable}")
                    break
            if self.program is not None:
                self.program.step(now)

    def _settle(self, now: float) -> None:
        """The current move is over (or cut short): keep where it left the arm."""
        if self.move is not None:
            self.q = self.move.q_at(now)
            if self.move.free:
                self.free_tcp = self.move.tcp_at(now)
            self.move = None
            self._cache = None

    def joints(self) -> np.ndarray:
        """Joint positions now (cached for 2 ms: the controller's own cycle)."""
        with self.lock:
            now = self.clock()
            if self.move is None:
                return self.q
            if self._cache is None or now - self._cache[0] > 0.002:
                self._cache = (now, self.move.q_at(now))
            return self._cache[1]

    def moving(self) -> bool:
        """True while the arm is in motion."""
        with self.lock:
            return self.move is not None and not self.move.profile.done(self.clock())

    # -- motion -------------------------------------------------------------------
    def tcp(self) -> list[float]:
        """The TCP pose now."""
        with self.lock:
            if self.move is not None and self.move.free:
                return self.move.tcp_at(self.clock())
            return self.free_tcp or self.arm.fk(self.joints())

    def start_move(self, kind: str, target: list[float], v: float, a: float) -> Move:
        """Begin a moveJ ('movej', joint target) or moveL ('movel', pose target).

        With reach_any, a moveL the arm cannot make (IKError) moves the TCP anyway.
        """
        with self.lock:
            now = self.clock()
            start = self.tcp()
            self.q = self.joints().copy()
            try:
                if self.free_tcp is not None and kind == "movel":
                    raise IKError("continuing a free move")
                self.move = Move(self.arm, kind, self.q, target, v, a, now, self.speed_fraction)
                self.free_tcp = None
            except IKError:
                if not self.reach_any or kind != "movel":
                    raise
                self.move = Move(self.arm, kind, self.q, target, v, a, now, self.speed_fraction,
                                 p0=start, free=True)
                self.free_tcp = list(target)
            self.last_target = list(target) if kind == "movel" else self.arm.fk(target)
            self._cache = None
            self.note(kind, f"to {[round(x, 4) for x in target]} in {self.move.profile.duration:.3f} s")
            return self.move

    def stop_motion(self, decel: float | None = None, kind: str = "l") -> None:
        """Decelerate the arm to standstill (stopl / stopj, or a safety stop's own decel)."""
        with self.lock:
            if self.move is None:
                return
            now = self.clock()
            same_space = (kind == "j") == (self.move.kind == "movej")
            if decel is None or decel <= 0 or not same_space:
                decel = self.timing.stop_decel_l if self.move.kind == "movel" else self.timing.stop_decel_j
            self.move.profile.stop(now, decel)
            self.note("stop", f"{self.move.kind} decelerating at {decel:g}")

    # -- programs -----------------------------------------------------------------
    def run_program(self, program: Any, name: str) -> None:
        """Start a program (replacing a running one); refused unless the arm is ready."""
        with self.lock:
            if self.program is not None:
                self.stop_program("replaced by a new program")
            if not self.ready_for_motion():
                self.note(
                    "program refused",
                    f"{name}: robot {p.ROBOT_MODES[self.robot_mode]}, safety {p.SAFETY_MODES[self.safety_mode]}",
                )
                return
            self.program, self.program_name = program, name
            self.runtime_state = p.PLAYING
            self.note("program started", name)
            program.start(self.clock())

    def halt_now(self, reason: str) -> None:
        """A category 0/1 stop (fault, e-stop): the arm stands still at once, power goes."""
        with self.lock:
            self._settle(self.clock())
            self.stop_program(reason)
            self.pending_mode = None
            self.robot_mode = p.POWER_OFF

    def stop_program(self, reason: str) -> None:
        """End the running program: the arm stops, every watchdog is removed."""
        with self.lock:
            if self.program is None:
                return
            self.stop_motion(kind="j")
            self.program = None
            self.runtime_state = p.STOPPED
            self.watchdogs.clear()
            self.note("program stopped", reason)

    # -- safety -------------------------------------------------------------------
    def protective_stop(self, reason: str = "protective stop") -> None:
        """A protective stop: category 2 stop, the program ends, unlock needed."""
        with self.lock:
            if self.safety_mode == p.NORMAL:
                self.safety_mode = p.PROTECTIVE_STOP
                self.pstop_at = self.clock()
                self.note("protective stop", reason)
                self.stop_program(reason)

    def emergency_stop(self, system: bool = False) -> None:
        """An e-stop (pendant, or the system input): the arm stops and loses power."""
        with self.lock:
            self.safety_mode = p.SYSTEM_EMERGENCY_STOP if system else p.ROBOT_EMERGENCY_STOP
            self.note("emergency stop", "system" if system else "robot")
            self.halt_now("emergency stop")

    def release_emergency_stop(self) -> None:
        """The e-stop button released: safety normal again, the arm stays powered off."""
        with self.lock:
            if self.safety_mode in (p.SYSTEM_EMERGENCY_STOP, p.ROBOT_EMERGENCY_STOP):
                self.safety_mode = p.NORMAL
                self.note("emergency stop released")

    def unlock_protective_stop(self) -> str:
        """The dashboard's 'unlock protective stop' answer."""
        with self.lock:
            if self.safety_mode != p.PROTECTIVE_STOP or self.pstop_at is None:
                return "Protective stop releasing"
            if self.clock() - self.pstop_at < self.timing.unlock_delay_s:
                return (
                    "Cannot unlock protective stop until 5s after occurrence. "
                    "Always inspect cause of protective stop before unlocking"
                )
            self.safety_mode = p.NORMAL
            self.pstop_at = None
            self.note("protective stop unlocked")
            return "Protective stop releasing"

    def restart_safety(self) -> None:
        """The dashboard's 'restart safety': a fault or violation clears, the arm is powered off."""
        with self.lock:
            if self.safety_mode in (p.FAULT, 8):
                self.safety_mode = p.NORMAL
                self.stop_program("safety restarted")
                self.pending_mode = None
                self.robot_mode = p.POWER_OFF
                self.note("safety restarted")

    def reset_twin(self) -> None:
        """Back to the start state (for test rigs): normal safety, powered, home pose, outputs off."""
        with self.lock:
            self.stop_program("twin reset")
            self.silent_until = 0.0  # the cable is back
            self.move = None
            self._cache = None
            self.q = np.array(self.home_q, float)
            self.free_tcp = None
            self.safety_mode = p.NORMAL
            self.pstop_at = None
            self.pending_mode = None
            self.robot_mode = p.RUNNING
            self.digital_out = 0
            self.last_target = None
            self.silent_until = 0.0
            self.arm.tcp = np.eye(4)
            self.note("twin reset")

    def power_on(self) -> None:
        """Power the arm (POWER_OFF -> POWER_ON -> IDLE); nothing in an e-stop."""
        with self.lock:
            if self.safety_mode == p.NORMAL and self.robot_mode == p.POWER_OFF:
                self.robot_mode = p.POWER_ON
                self.pending_mode = (self.clock() + self.timing.power_on_s, p.IDLE)
                self.note("power on")

    def power_off(self) -> None:
        """Cut arm power (the program stops)."""
        with self.lock:
            self.stop_program("power off")
            self.pending_mode = None
            self.robot_mode = p.POWER_OFF
            self.note("power off")

    def brake_release(self) -> None:
        """Release the brakes (IDLE -> RUNNING)."""
        with self.lock:
            if self.safety_mode == p.NORMAL and self.robot_mode == p.IDLE and self.pending_mode is None:
                self.pending_mode = (self.clock() + self.timing.brake_release_s, p.RUNNING)
                self.note("brake release")

    # -- I/O and RTDE inputs --------------------------------------------------------
    def apply_inputs(self, values: dict[str, Any]) -> None:
        """One RTDE data package from a client: registers, digital outputs, speed slider."""
        with self.lock:
            now = self.clock()
            for name, value in values.items():
                self.input_updates[name] = now
                if name.startswith("input_int_register_"):
                    self.in_int[int(name.rsplit("_", 1)[1])] = int(value)
                elif name.startswith("input_double_register_"):
                    self.in_double[int(name.rsplit("_", 1)[1])] = float(value)
            self._masked(values, "standard_digital_output", 0)
            self._masked(values, "configurable_digital_output", 8)
            self._masked(values, "tool_digital_output", 16)
            if values.get("speed_slider_mask") == 1:
                self.speed_fraction = min(max(float(values.get("speed_slider_fraction", 1.0)), 0.0), 1.0)
            if self.program is not None:
                self.program.step(now)

    def _masked(self, values: dict[str, Any], name: str, shift: int) -> None:
        mask = int(values.get(f"{name}_mask", 0))
        if not mask:
            return
        if name == "tool_digital_output":
            mask &= 0b11
            self.tool_changed_at = self.clock()
        value = int(values.get(name, 0))
        self.digital_out = (self.digital_out & ~(mask << shift)) | ((value & mask) << shift)
        at = [round(v, 4) for v in self.tcp()[:3]]
        self.note("digital output", f"{name} mask {mask:#x} value {value:#x} at {at}")

    def digital_inputs(self) -> int:
        """Digital input bits: tool inputs 0/1 (bits 16/17) follow the gripper's outputs."""
        with self.lock:
            if self.clock() - self.tool_changed_at < self.timing.gripper_s:
                return 0
            return self.digital_out & (0b11 << 16)

    # -- the RTDE output side ------------------------------------------------------
    def outputs(self, names: list[str]) -> list[Any]:
        """Current values of these RTDE output fields, in order."""
        with self.lock:
            q = self.joints()
            now = self.clock()
            values = self._fields(q, now)
            out = []
            for name in names:
                if name in values:
                    out.append(values[name])
                elif name.startswith("output_int_register_"):
                    out.append(self.out_int[int(name.rsplit("_", 1)[1])])
                elif name.startswith("output_double_register_"):
                    out.append(self.out_double[int(name.rsplit("_", 1)[1])])
                else:
                    out.append(_zero(p.field_type(name, "output")))
            return out

    def _fields(self, q: np.ndarray, now: float) -> dict[str, Any]:
        tcp = self.tcp()
        speed = self.move.speed(now) if self.move is not None else 0.0
        status = (1 if self.robot_mode in (p.POWER_ON, p.IDLE, p.RUNNING) else 0) | (
            2 if self.runtime_state == p.PLAYING else 0
        )
        qd = [0.0] * 6
        if self.move is not None and self.move.kind == "movej" and self.move.profile.length > 0:
            qd = list((self.move.q1 - self.move.q0) * speed / self.move.profile.length)
        return {
            "timestamp": now - self.started,
            "actual_q": list(q), "target_q": list(q), "actual_qd": qd, "target_qd": qd,
            "actual_TCP_pose": tcp, "target_TCP_pose": tcp,
            "robot_mode": self.robot_mode, "safety_mode": self.safety_mode,
            "safety_status": self.safety_mode,
            "safety_status_bits": p.safety_status_bits(self.safety_mode),
            "robot_status_bits": status, "runtime_state": self.runtime_state,
            "actual_digital_output_bits": self.digital_out,
            "actual_digital_input_bits": self.digital_inputs(),
            "speed_scaling": self.speed_fraction, "target_speed_fraction": self.speed_fraction,
            "actual_main_voltage": 48.0 if self.robot_mode != p.POWER_OFF else 0.0,
            "actual_robot_voltage": 48.0 if self.robot_mode in (p.IDLE, p.RUNNING) else 0.0,
            "joint_mode": [253 if self.robot_mode == p.RUNNING else 236] * 6,
            "joint_temperatures": [30.0] * 6, "payload": self.payload,
            "actual_execution_time": 0.3, "tool_output_voltage": 24,
            "actual_TCP_speed_scalar": speed if self.move is not None and self.move.kind == "movel" else 0.0,
        }

    def state(self) -> dict[str, Any]:
        """The twin's whole state as JSON-ready data (the control port's `state`)."""
        with self.lock:
            q = self.joints()
            return {
                "model": self.model,
                "serial": self.serial,
                "robot_mode": p.ROBOT_MODES[self.robot_mode],
                "safety_mode": p.SAFETY_MODES[self.safety_mode],
                "runtime_state": p.RUNTIME_STATES[self.runtime_state],
                "program": self.program_name if self.program is not None else None,
                "moving": self.moving(),
                "q": [round(float(v), 6) for v in q],
                "tcp": [round(v, 6) for v in self.tcp()],
                "digital_out": self.digital_out,
                "last_target": self.last_target,
                "tool_out": [(self.digital_out >> 16) & 1, (self.digital_out >> 17) & 1],
                "watchdogs": [wd.__dict__ for wd in self.watchdogs],
                "events": [e.__dict__ for e in self.events[-120:]],
            }


def _zero(kind: str) -> Any:
    if kind.startswith("VECTOR"):
        return [0] * (3 if kind == "VECTOR3D" else 6)
    return 0.0 if kind == "DOUBLE" else (False if kind == "BOOL" else 0)
