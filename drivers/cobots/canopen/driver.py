"""A CANopen robot (a gantry or an articulated arm) made of CiA 402 drives, through `canopen`.

At connect: each axis's device description is checked for the objects profile position needs
(one line naming the node and the object when one is missing), each drive is set up by SDO in
NMT pre-operational (axis.py: heartbeat, 6060h = 1, quick stop 605Ah, software limits 607Dh,
following error, homing parameters, PDOs mapped by object), then NMT operational. Connect never
enables a drive, never resets a fault and never homes: a drive found in switch on disabled, a
fault or quick stop stays there until the crew acknowledges (`acknowledge`). A motion is solved
whole (kinematics.py) and run as synchronised profile-position set-points (motion.py).
"""

from __future__ import annotations

import functools
import logging
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from appliance.errors import ConfigError
from appliance.execution.canopen_robots import ArmSettings, GantrySettings, default_gantry
from appliance.execution.driver import (
    CobotCommandError,
    CobotConnectionError,
    CobotDriver,
    CobotEmergencyStopError,
    CobotError,
    CobotFaultError,
    CobotFollowingError,
    CobotLinkFaultError,
    CobotLostError,
    CobotProtectiveStopError,
    CobotTimeoutError,
    Motion,
    MotionState,
    MotionStatus,
    RobotMode,
    RobotStatus,
)
from appliance.execution.poses import Pose
from appliance.execution.settings import ActionDurations, CanopenSettings, ExecutionSettings
from appliance.planning.settings import RobotSettings
from drivers.cobots.canopen import network as shared_network
from drivers.cobots.canopen.axis import (
    CW_ENABLE,
    CW_HALT,
    CW_NEW_SETPOINT,
    CW_QUICK_STOP,
    HOMING,
    PP,
    SW_ACK,
    SW_FOLLOWING,
    Axis,
    MissingObject,
    has,
    state_name,
)
from drivers.cobots.canopen.descriptions import DescriptionError, readable
from drivers.cobots.canopen.kinematics import Unreachable, kinematics_of
from drivers.cobots.canopen.motion import Run, Worker, segments_of, synchronised

# the mode (6060h) goes by SDO; canopen's 402 profile need not warn that no PDO carries it
logging.getLogger("canopen.profiles.p402").setLevel(logging.ERROR)

EMCY_HEARTBEAT, EMCY_VOLTAGE, EMCY_FOLLOWING = 0x8130, 0x3220, 0x8611
#: stops the drives report latch until the crew; LOST does not: a box starved for a moment
#: must not strand its robots, and a drive that really lost the box faults itself (1016h)
LATCHING = (RobotMode.FAULT, RobotMode.PROTECTIVE_STOP, RobotMode.EMERGENCY_STOP)
RECOVER = ("reset_fault", "enable", "power_on", "release_brakes", "unlock_protective_stop")


class CobotNotReadyError(CobotFaultError):
    """A drive is not enabled or not homed: nothing failed, the robot waits for the crew."""


class CanopenCobot(CobotDriver):
    """One robot: its CiA 402 axes on a shared canopen Network, moved in profile position mode."""

    speed_scaled = True

    def __init__(self, name: str, robot: GantrySettings | ArmSettings, settings: CanopenSettings,
                 durations: ActionDurations | None = None, timeout_factor: float = 3.0) -> None:
        self.name = name
        self.robot = robot
        self.settings = settings
        self.durations = durations or ActionDurations()
        self.timeout_factor = timeout_factor
        try:
            self.kinematics = kinematics_of(robot)
        except Unreachable as exc:
            raise ConfigError(None, f"execution.canopen.robots.{name}: {exc}") from None
        self.axis_names: list[str] = list(self.kinematics.names)
        self.axes: list[Axis] = []
        self.shared: shared_network.SharedNetwork | None = None
        self.changed = threading.Condition(threading.RLock())
        self.runs: dict[int, Run] = {}
        self.current: Run | None = None
        self.emcy: dict[int, CobotError] = {}
        self.homed: set[int] = set()
        self.box_stopped = False  # the box quick-stopped the axes (hold/close), not the drives
        self.holding: str | None = None
        self._last_error: CobotError | None = None
        self._frozen: RobotStatus | None = None  # status during an acknowledgement
        self._tcp_cache: tuple[tuple[float | None, ...], Pose] | None = None
        self.latched: RobotStatus | None = None  # the stop the crew has not acknowledged yet
        self.outputs: dict[tuple[int, int, int], int] = {}
        self.identity: dict[str, Any] = {}
        self._next = 0
        self.speed_fraction = 1.0

    @classmethod
    def from_settings(cls, robot: RobotSettings, settings: ExecutionSettings,
                      clock: Callable[[], float] | None = None, seed: int = 0) -> CanopenCobot:
        """The CANopen robot for a team robot: its description, or the default gantry of its node id."""
        described = robot_of(robot, settings.canopen)
        if settings.canopen.twins:
            from drivers.cobots.canopen.twins import ensure_drive_twin

            ensure_drive_twin(settings.canopen, robot.name, described)
        return cls(robot.name, described, settings.canopen, settings.durations_s,
                   settings.liveness.motion_timeout_factor)

    # -- connect / close -------------------------------------------------------------------------
    def connect(self, timeout_s: float = 2.0) -> None:
        """Check the descriptions, set every drive up by SDO, NMT start; enables nothing."""
        timeout_s = max(timeout_s, self.settings.connect_timeout_s)
        self.close()
        try:
            axes = []
            for name, settings in zip(self.axis_names, self.kinematics.axes, strict=True):
                path, repairs = readable(shared_network.eds_path(settings.eds or self.settings.eds))
                axes.append(Axis(name, settings, path, self.settings.status_period_ms))
                axes[-1].notes += repairs
        except (MissingObject, DescriptionError) as exc:
            raise CobotConnectionError(self.name, str(exc)) from None
        try:
            self.shared = shared_network.acquire(self.settings, self.name, timeout_s)
        except (OSError, can.CanError, ValueError, ImportError) as exc:
            raise CobotConnectionError(
                self.name, f"cannot open CAN bus {self.settings.interface}:{self.settings.channel}: {exc}"
            ) from None
        self.axes = axes
        for axis in axes:
            node = axis.node
            node.sdo.RESPONSE_TIMEOUT = self.settings.sdo_timeout_s
            node.TIMEOUT_SWITCH_STATE_FINAL = node.TIMEOUT_SWITCH_STATE_SINGLE = 1.0
            node.TIMEOUT_RESET_FAULT = node.TIMEOUT_CHECK_TPDO = 1.0
            self.shared.network.add_node(node)
            node.nmt.add_heartbeat_callback(functools.partial(self._on_heartbeat, axis))
            node.emcy.add_callback(functools.partial(self._on_emcy, axis))
            axis.on_change = self._notify
        try:
            self._configure(timeout_s)
        except SdoCommunicationError as exc:
            self.close()
            raise CobotTimeoutError(self.name, f"a drive does not answer SDO: {exc}", "connect", timeout_s) from None
        except SdoAbortedError as exc:
            self.close()
            raise CobotCommandError(self.name, f"a drive refused its set-up: {exc}") from None
        except MissingObject as exc:
            self.close()
            raise CobotConnectionError(self.name, str(exc)) from None
        except (RuntimeError, canopen.nmt.NmtError) as exc:
            self.close()
            raise CobotTimeoutError(self.name, f"set-up failed: {exc}", "connect", timeout_s) from None

    def _configure(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        synced = bool(self.settings.sync_period_ms)
        for axis in self.axes:
            while True:  # a drive still booting answers a little later
                axis.node.nmt.state = "PRE-OPERATIONAL"
                try:
                    _ = axis.node.sdo[0x1000].raw
                    break
                except SdoCommunicationError:
                    if time.monotonic() > deadline:
                        raise
            identity = axis.configure(self.settings.heartbeat_ms, self.settings.box_node_id,
                                      self.settings.box_timeout_ms, synced)
            self.identity[axis.name] = {"node_id": axis.node_id, **identity, "notes": axis.notes}
        self._check_gripper()
        sync = self.shared.network.sync  # type: ignore[union-attr]
        if synced and getattr(sync, "_task", None) is None:  # one producer per bus
            sync.start(self.settings.sync_period_ms / 1000)
        for axis in self.axes:
            axis.node.nmt.state = "OPERATIONAL"
        for axis in self.axes:
            axis.node.nmt.wait_for_heartbeat(max(4 * self.settings.heartbeat_ms / 1000, deadline - time.monotonic()))
            axis.values.setdefault(0x6041, axis.node.sdo[0x6041].raw)
            axis.values.setdefault(0x6064, axis.node.sdo[0x6064].raw)
            axis.status_at = axis.status_at or time.monotonic()
            axis.cw = CW_ENABLE if state_name(axis.statusword) == "operation enabled" else 0

    def _check_gripper(self) -> None:
        grip = self.robot.gripper
        if grip is None:
            return
        axis = self._gripper_axis()
        if axis is None:
            raise MissingObject(f"gripper node {grip.node_id}: not one of this robot's axes")
        where = [(grip.index, grip.subindex)] + ([tuple(grip.closed_input[:2])] if grip.closed_input else [])
        for index, sub in where:
            if not has(axis.node.object_dictionary, index, sub):
                raise MissingObject(f"{axis.label()}: the device description lacks {index:04X}h:{sub:02X} "
                                    "for the gripper")
        self.outputs[(grip.node_id, grip.index, grip.subindex)] = axis.node.sdo[grip.index][grip.subindex].raw

    def _gripper_axis(self) -> Axis | None:
        grip = self.robot.gripper
        return next((a for a in self.axes if grip is not None and a.node_id == grip.node_id), None)

    def close(self) -> None:
        """Quick-stop every axis (the drives stay in quick stop active), then leave the bus."""
        with self.changed:
            for run in self.runs.values():
                if run.state is MotionState.RUNNING:
                    run.cancel.set()
                    run.state = MotionState.CANCELLED
            axes, self.axes = self.axes, []
            for axis in axes:
                try:
                    if state_name(axis.statusword) == "operation enabled":
                        axis.control(CW_QUICK_STOP)
                        self.box_stopped = True
                except (can.CanError, OSError, RuntimeError, KeyError):
                    pass
                axis.node.remove_network()
            self.changed.notify_all()
        if self.shared is not None:
            shared_network.release(self.settings, self.name)
        self.shared = None
        self.homed.clear()

    # -- callbacks (the network's notifier thread) -------------------------------------------------
    def _notify(self) -> None:
        with self.changed:
            self.changed.notify_all()

    def _on_heartbeat(self, axis: Axis, state: int) -> None:
        axis.heartbeat_at = time.monotonic()
        axis.nmt_state = state

    def _on_emcy(self, axis: Axis, entry: canopen.emcy.EmcyError) -> None:
        with self.changed:
            if entry.code & 0xFF00 == 0:
                self.emcy.pop(axis.node_id, None)
            else:
                self.emcy[axis.node_id] = _typed(self.name, axis, entry)
            self.changed.notify_all()

    # -- motions -----------------------------------------------------------------------------------
    def start(self, motion: Motion) -> int:
        """Solve the motion whole, then run it in a worker thread; returns at once."""
        with self.changed:
            status = self.status()
            if not status.available:
                raise status.error or CobotCommandError(self.name, f"not ready ({status.mode.value})")
            if self.current is not None and self.current.state is MotionState.RUNNING:
                raise CobotCommandError(self.name, "a motion is running; cancel it first")
            here = [a.position if a.position is not None else 0.0 for a in self.axes]
            try:
                segments = segments_of(motion, self.kinematics.solve, here)  # type: ignore[arg-type]
            except Unreachable as exc:
                raise CobotCommandError(self.name, str(exc)) from None
            nominal, at = 0.0, here
            for seg in segments:
                if seg.values is not None:
                    nominal += synchronised(self.axes, at, seg.values, 1.0)[1]
                    at = seg.values
            speed = self.speed
            if motion.duration_s:  # one time base with its partners: never faster than asked
                speed = min(speed, nominal / motion.duration_s) if nominal > 0 else speed
            timeout = motion.timeout_s or max(self.durations.of(motion.kind), nominal / speed) * self.timeout_factor
            self._next += 1
            run = Run(motion, segments, timeout, speed)
            self.runs[self._next] = self.current = run
            worker = Worker(self.name, self.axes, self.changed, self._problem,
                            lambda kind, cancel: self._grip(run, kind, cancel),
                            lambda: min(self.speed, run.speed), self.settings.sdo_timeout_s * 4,
                            lambda: self._stop_axes(CW_ENABLE | CW_HALT))
            threading.Thread(target=worker.run, args=(run,), name=f"canopen-{self.name}", daemon=True).start()
            return self._next

    def _problem(self) -> CobotError | None:
        status = self.status()
        return None if status.available else status.error or CobotFaultError(self.name, status.why)

    def _grip(self, run: Run, kind: str, cancel: threading.Event) -> None:
        grip, axis = self.robot.gripper, self._gripper_axis()
        if grip is None or axis is None:
            return
        key = (grip.node_id, grip.index, grip.subindex)
        value = self.outputs.get(key, 0)
        value = value | (1 << grip.bit) if kind == "close" else value & ~(1 << grip.bit)
        try:
            axis.node.sdo[grip.index][grip.subindex].raw = value
        except (SdoCommunicationError, SdoAbortedError) as exc:
            raise CobotCommandError(self.name, f"gripper output {grip.index:04X}h not written: {exc}") from None
        self.outputs[key] = value
        if cancel.wait(grip.grip_s):  # the valve's time; a cancel cuts it short
            return
        if grip.closed_input is not None:
            index, sub, bit = grip.closed_input
            closed = bool(axis.node.sdo[index][sub].raw >> bit & 1) if sub else bool(
                axis.node.sdo[index].raw >> bit & 1)
            if closed != (kind == "close"):
                raise CobotFaultError(self.name, f"gripper did not {kind} (input {index:04X}h bit {bit})")
        self.holding = run.motion.component_id if kind == "close" else None

    def poll(self, handle: int) -> MotionStatus:
        """The worker's state (never blocks)."""
        run = self.runs.get(handle)
        if run is None:
            return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
        if run.state is MotionState.RUNNING:
            problem = self._problem()  # a silent robot wakes no worker: see it here
            if problem is not None:
                with self.changed:
                    if run.state is MotionState.RUNNING:
                        run.state, run.error = MotionState.FAILED, problem
                        run.cancel.set()
                        self._stop_axes(CW_ENABLE | CW_HALT)
        return MotionStatus(run.state, run.error.message if run.error else "", run.error)

    def cancel(self, handle: int) -> None:
        """Halt (controlword bit 8) if this motion is running."""
        run = self.runs.get(handle)
        if run is not None and run.state is MotionState.RUNNING:
            self._cancel_all(CW_ENABLE | CW_HALT)

    def halt(self) -> None:
        """Halt bit on every axis: the robot stops on its deceleration ramp and stays enabled."""
        self._cancel_all(CW_ENABLE | CW_HALT)

    def hold(self) -> None:
        """Halt every axis on its ramp, grip kept; the base class refuses motions until resume."""
        self._cancel_all(CW_ENABLE | CW_HALT)

    def _cancel_all(self, word: int) -> None:
        with self.changed:
            for run in self.runs.values():
                if run.state is MotionState.RUNNING:
                    run.cancel.set()
                    run.state = MotionState.CANCELLED
            self._stop_axes(word)
            self.changed.notify_all()

    def _stop_axes(self, word: int) -> None:
        for axis in list(self.axes):
            try:
                if state_name(axis.statusword) == "operation enabled":
                    axis.control(word)
            except (can.CanError, OSError, RuntimeError):
                pass

    def set_speed(self, fraction: float) -> None:
        """Scale later set-points, and re-send a slower running one at once (bit 5, change now)."""
        old = self.speed
        super().set_speed(fraction)
        run = self.current
        if run is None or run.state is not MotionState.RUNNING or self.speed >= old:
            return
        seg = run.segments[run.segment] if run.segment < len(run.segments) else None
        if seg is None or seg.values is None:
            return
        here = [a.position or 0.0 for a in self.axes]
        profiles, _ = synchronised(self.axes, here, seg.values, min(self.speed, run.speed))
        for axis, profile in zip(self.axes, profiles, strict=True):
            axis.send_profile(profile)
            axis.set_point(profile.target, immediately=True)

    # -- the crew's acknowledgements ---------------------------------------------------------------
    def acknowledge(self, action: str, by: str) -> None:
        """The crew's acknowledgement: fault reset and enable, or homing (6060h = 6), or resume.

        While it runs, status() keeps showing the stop it started from: the drives' passing
        states (ready to switch on, switched on) are no new stops for subscribers."""
        self._frozen = self.status()
        try:
            if action == "home":
                self._home()
            elif action in RECOVER or (action == "resume" and self.box_stopped):
                self._enable(action)
        finally:
            self._frozen = None
        status = self.status()
        if not status.available:
            raise status.error or CobotCommandError(self.name, status.why)

    def reset(self) -> None:
        """Fault reset and enable every axis (only the crew's acknowledgement calls it)."""
        self.acknowledge("reset_fault", "reset")

    def _enable(self, action: str) -> None:
        if not self.axes:
            raise CobotConnectionError(self.name, "not connected")
        lost = self._frozen or self.status()
        if lost.mode in (RobotMode.LOST, RobotMode.DISCONNECTED):
            raise lost.error or CobotConnectionError(self.name, "not connected")
        try:
            for axis in self.axes:
                axis.release()
                node, name = axis.node, state_name(axis.node.sdo[0x6041].raw)
                node.tpdo_values[0x6041] = axis.values[0x6041] = node.sdo[0x6041].raw
                if name == "operation enabled":
                    continue
                if name == "quick stop active" and action == "resume":
                    axis.control(CW_ENABLE)  # transition 16 (605Ah = 5..8)
                elif name in ("fault", "fault reaction active"):
                    node.reset_from_fault()
                else:
                    node.state = "OPERATION ENABLED"
                axis.cw = CW_ENABLE
                self.emcy.pop(axis.node_id, None)
        except (SdoCommunicationError, RuntimeError, ValueError) as exc:
            raise CobotTimeoutError(self.name, f"{action} failed: {exc}", "connect", 1.0) from None
        self.box_stopped = False
        self.emcy.clear()
        self.latched = None

    def _home(self) -> None:
        """Home every axis that has a homing method, one at a time, then back to profile position."""
        for axis in self.axes:
            h = axis.settings.homing
            if h is None:
                continue
            if state_name(axis.statusword) != "operation enabled":
                raise CobotCommandError(self.name, f"axis {axis.name} is not enabled: acknowledge 'enable' first")
            node = axis.node
            try:
                node.sdo[0x6060].raw = HOMING
                axis.control(CW_ENABLE)
                axis.control(CW_ENABLE | CW_NEW_SETPOINT)  # homing operation start (bit 4)
                with self.changed:
                    end = time.monotonic() + h.timeout_s
                    while not (axis.statusword & SW_ACK and axis.statusword & 0x0400):
                        if axis.statusword & SW_FOLLOWING or state_name(axis.statusword) == "fault":
                            raise CobotFaultError(self.name, f"axis {axis.name} homing error")
                        if time.monotonic() > end:
                            raise CobotTimeoutError(self.name, f"axis {axis.name} not homed in {h.timeout_s:g} s",
                                                    "motion", h.timeout_s)
                        self.changed.wait(0.05)
                axis.control(CW_ENABLE)
                node.sdo[0x6060].raw = PP
            except (SdoCommunicationError, SdoAbortedError) as exc:
                raise CobotCommandError(self.name, f"axis {axis.name} homing: {exc}") from None
            self.homed.add(axis.node_id)

    # -- liveness ------------------------------------------------------------------------------------
    def status(self) -> RobotStatus:
        """The drives' status, with a stop latched: a drive that left its stop by itself (or by a
        stale halt word, transition 16) stays stopped for the box until the crew acknowledges."""
        frozen = self._frozen
        if frozen is not None:
            return frozen
        now = self._status()
        if now.mode in LATCHING and not isinstance(now.error, CobotNotReadyError):
            if self.latched is None:
                self.latched = now
            return now
        if self.latched is not None and now.mode is not RobotMode.DISCONNECTED:
            return self._st(self.latched.mode, self.latched.error, now.silent_s)
        return now

    def _status(self) -> RobotStatus:
        """From heartbeats, status PDO ages, the bus, every statusword and the EMCYs (never blocks)."""
        axes = self.axes
        if not axes or self.shared is None:
            return RobotStatus(RobotMode.DISCONNECTED, holding=self.holding)
        now = time.monotonic()
        hb_limit = 2 * self.settings.heartbeat_ms / 1000
        pdo_limit = 3 * self.settings.status_period_ms / 1000
        silent = max(now - (a.heartbeat_at or now) for a in axes)
        if self.shared.failed:
            return self._st(RobotMode.LOST, CobotLostError(self.name, f"CAN bus down: {self.shared.failed}", silent),
                            silent)
        for a in axes:
            hb_age = now - a.heartbeat_at if a.heartbeat_at else 0.0
            pdo_age = now - a.status_at if a.status_at and a.timed else 0.0
            if hb_age > hb_limit or pdo_age > max(pdo_limit, hb_limit):
                what = "heartbeat" if hb_age > hb_limit else "status PDO"
                return self._st(RobotMode.LOST, CobotLostError(
                    self.name, f"axis {a.name} (node {a.node_id}) {what} missed for {max(hb_age, pdo_age):.2f} s",
                    max(hb_age, pdo_age)), silent)
        names = [(a, state_name(a.statusword)) for a in axes]
        for a, name in names:
            if name in ("fault", "fault reaction active"):
                error = self.emcy.get(a.node_id) or CobotFaultError(self.name, f"axis {a.name} (node {a.node_id}) fault")
                return self._st(RobotMode.FAULT, error, silent)
        for a, name in names:
            estop = self.emcy.get(a.node_id)
            if isinstance(estop, CobotEmergencyStopError) and name != "operation enabled":
                return self._st(RobotMode.EMERGENCY_STOP, estop, silent)
        for a, name in names:
            if name == "quick stop active" or a.quick_stopped:  # seen by the callback, never missed
                why = "held by the box" if self.box_stopped else "quick stop"
                return self._st(RobotMode.PROTECTIVE_STOP, CobotProtectiveStopError(
                    self.name, f"axis {a.name} (node {a.node_id}) {why}: the crew acknowledges"), silent)
        for a, name in names:
            if name != "operation enabled":
                return self._st(RobotMode.FAULT, CobotNotReadyError(
                    self.name, f"axis {a.name} (node {a.node_id}) {name}: the crew acknowledges 'enable'"), silent)
        for a in axes:
            if a.settings.homing is not None and a.settings.homing.required and a.node_id not in self.homed:
                return self._st(RobotMode.FAULT, CobotNotReadyError(
                    self.name, f"axis {a.name} (node {a.node_id}) not homed: the crew acknowledges 'home'"), silent)
        return self._st(RobotMode.READY, None, silent)

    def _st(self, mode: RobotMode, error: CobotError | None, silent: float) -> RobotStatus:
        last = self._last_error  # the same stop keeps one error object (subscribers see changes only)
        if error is not None and last is not None and type(error) is type(last) and error.message == last.message:
            error = last
        self._last_error = error
        return RobotStatus(mode, error, self.holding, silent, tcp=self._tcp())

    def _tcp(self) -> Pose | None:
        """The tool where the drives last reported (forward kinematics, recomputed on a change)."""
        values = [a.position for a in self.axes]
        if not values or any(v is None for v in values):
            return None
        key = tuple(values)
        if self._tcp_cache is None or self._tcp_cache[0] != key:
            pose = self.kinematics.forward(list(values))  # type: ignore[arg-type]
            self._tcp_cache = (key, Pose(pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw, frame=self.name))
        return self._tcp_cache[1]

    def positions(self) -> list[float | None]:
        """Each axis's position actual (6064h) in its units, as last reported."""
        return [a.position for a in self.axes]

    def info(self) -> dict[str, Any]:
        """Identity read at connect (1018h), per axis, and what each drive could not take."""
        return {"driver": "canopen", "kind": self.robot.kind, "axes": self.identity}

    def health(self) -> dict[str, Any]:
        """Health plus driver, robot kind and node ids."""
        out = super().health()
        out.update(driver="canopen", kind=self.robot.kind, nodes=[a.node_id for a in self.kinematics.axes])
        return out


def robot_of(robot: RobotSettings, settings: CanopenSettings) -> GantrySettings | ArmSettings:
    """The robot's description from `execution.canopen.robots`, else the default gantry of its node id."""
    described = settings.robots.get(robot.name)
    if described is not None:
        return described
    node_id = node_id_of(robot, settings)
    if node_id * 10 + 4 > 126:
        raise ConfigError(None, f"team.robots.{robot.name}.can_node_id: {node_id} leaves no room for the "
                          "default gantry's nodes 10n+1..10n+4; describe it in execution.canopen.robots")
    return default_gantry(node_id * 10)


def node_id_of(robot: RobotSettings, settings: CanopenSettings) -> int:
    """The robot's number: `can_node_id`, else the number its name ends with (cobot_2 -> 2)."""
    node_id = robot.can_node_id
    if node_id is None:
        digits = re.search(r"(\d+)$", robot.name)
        node_id = int(digits.group(1)) if digits else None
    if node_id is None or not 1 <= node_id <= 126 or node_id == settings.box_node_id:
        raise ConfigError(None, f"team.robots.{robot.name}.can_node_id: set a node id 1..126 "
                          "(other than the box's) for driver 'canopen'")
    return node_id


def _typed(robot: str, axis: Axis, entry: canopen.emcy.EmcyError) -> CobotError:
    """An EMCY frame as the error the executor acts on."""
    text = entry.data.rstrip(b"\0").decode("ascii", "replace")
    detail = (f"axis {axis.name} (node {axis.node_id}) EMCY {entry.code:#06x} "
              f"{entry.get_desc() or 'device specific'}" + (f" ({text})" if text else ""))
    if entry.code == EMCY_VOLTAGE:
        return CobotEmergencyStopError(robot, detail)
    if entry.code == EMCY_FOLLOWING:
        return CobotFollowingError(robot, detail, entry.code, entry.register)
    if entry.code == EMCY_HEARTBEAT:
        return CobotLinkFaultError(robot, f"{detail}: the drive lost the box's heartbeat", entry.code, entry.register)
    return CobotFaultError(robot, detail, entry.code, entry.register)
