"""ur-rtde's three interfaces and the dashboard for one controller; used from one thread only.

ur-rtde objects are not safe to share between threads (every command writes the same input
registers), so the driver's worker thread is the only caller of this class.
"""

from __future__ import annotations

import atexit
import ctypes
import threading
import time
from dataclasses import dataclass
from typing import Any

from appliance.execution.driver import (
    CobotCommandError,
    CobotConnectionError,
    CobotEmergencyStopError,
    CobotError,
    CobotFaultError,
    CobotProtectiveStopError,
    CobotTimeoutError,
)
from appliance.execution.settings import URSettings
from drivers.cobots.ur import protocol as p

VARIABLES = [
    "timestamp", "robot_mode", "safety_mode", "safety_status_bits", "runtime_state",
    "actual_TCP_pose", "actual_digital_input_bits", "actual_digital_output_bits",
]


@dataclass(frozen=True)
class Snapshot:
    """What the controller last reported (RTDE), and when the box got it (monotonic)."""

    at: float
    timestamp: float
    connected: bool
    robot_mode: int
    safety_mode: int
    safety_bits: int
    runtime_state: int
    tcp: tuple[float, ...]
    digital_in: int
    digital_out: int


def _ur() -> Any:
    """ur-rtde's modules, imported only when a UR robot is configured."""
    try:
        import dashboard_client
        import rtde_control
        import rtde_io
        import rtde_receive
    except ImportError as exc:
        raise CobotConnectionError("ur", f"ur-rtde is not installed (pip install 'framewright[ur]'): {exc}") from None
    return dashboard_client, rtde_control, rtde_receive, rtde_io


def safety_error(robot: str, safety_mode: int, robot_mode: int) -> CobotError | None:
    """The typed error a safety or robot mode means, None when the arm may move."""
    name = p.SAFETY_MODES.get(safety_mode, str(safety_mode))
    if safety_mode in (p.SYSTEM_EMERGENCY_STOP, p.ROBOT_EMERGENCY_STOP):
        return CobotEmergencyStopError(robot, f"emergency stop ({name})")
    if safety_mode in (p.PROTECTIVE_STOP, 5, 12, 13):
        return CobotProtectiveStopError(robot, f"protective stop ({name})")
    if safety_mode not in (p.NORMAL, 2):
        return CobotFaultError(robot, f"safety {name}", code=safety_mode)
    if robot_mode != p.RUNNING:
        mode = p.ROBOT_MODES.get(robot_mode, str(robot_mode))
        return CobotFaultError(robot, f"robot mode {mode} (not powered with brakes released)", code=robot_mode)
    return None


def grip_confirmed(settings: URSettings, snap: Snapshot, closed: bool) -> bool:
    """The gripper's input in this state reads `closed` (True when no input is configured)."""
    if settings.gripper_input is None:
        return True
    bit = settings.gripper_input + (16 if settings.gripper_io == "tool" else 0)
    return bool(snap.digital_in >> bit & 1) == closed


def gripper_closed(settings: URSettings, snap: Snapshot) -> bool:
    """Whether the gripper's output is high (closed) in this state."""
    bit = settings.gripper_output + (16 if settings.gripper_io == "tool" else 0)
    return bool(snap.digital_out >> bit & 1)


class URLink:
    """Dashboard + RTDE receive/control/IO for one UR controller at `host`."""

    def __init__(self, robot: str, host: str, settings: URSettings) -> None:
        self.robot, self.host, self.s = robot, host, settings
        self.dash: Any = None
        self.recv: Any = None
        self.ctrl: Any = None
        self.io: Any = None
        self.identity: dict[str, Any] = {}

    # -- connect and recover --------------------------------------------------------
    def open(self, timeout_s: float, power: bool = False) -> None:
        """Reach the controller, start ur-rtde's control script; `power` (the crew's
        acknowledgement only): power the arm on and release its brakes first.

        One robot at a time: ur-rtde's constructors hold the GIL throughout (0.1-0.5 s), and
        so stall the keep-alive of every other robot the box drives.
        """
        with _OPENING:
            self._open(timeout_s, power)

    def _open(self, timeout_s: float, power: bool) -> None:
        dashboard_client, rtde_control, rtde_receive, rtde_io = _ur()
        deadline = time.monotonic() + timeout_s
        try:
            self.dash = dashboard_client.DashboardClient(self.host)
            self.dash.connect(int(min(timeout_s, 5.0) * 1000))
            version = self.dash.polyscopeVersion()
            self.identity = {"vendor": "Universal Robots", "host": self.host, "firmware": version,
                             "model": self.dash.getRobotModel()}
            major, minor = (int(x) for x in version.split(".")[:2])
            if (major, minor) >= (5, 6):
                self.identity["serial"] = self.dash.getSerialNumber()
                if not self.dash.isInRemoteControl():
                    raise CobotCommandError(self.robot, "the controller is in local control: "
                                            "switch it to remote control on the teach pendant")
            self.power_up(deadline, allowed=power)
            self._open_rtde(rtde_control, rtde_receive, rtde_io, deadline)
            self.configure()
        except RuntimeError as exc:
            self.close()
            raise CobotConnectionError(self.robot, f"UR controller {self.host}: {exc}") from None
        except CobotError:
            self.close()
            raise

    def _open_rtde(self, rtde_control: Any, rtde_receive: Any, rtde_io: Any, deadline: float) -> None:
        """The RTDE receive, control and IO links. The controller frees an earlier session's
        input registers only when that session's sockets close (ur-rtde disconnects in the
        background, about 0.5 s), so "registers are already in use" is retried for up to 3 s."""
        recv = ctrl = None
        deadline = min(deadline, time.monotonic() + 3.0)
        while True:
            try:
                recv = recv or rtde_receive.RTDEReceiveInterface(self.host, self.s.frequency_hz, VARIABLES)
                self.recv = recv
                ctrl = ctrl or rtde_control.RTDEControlInterface(
                    self.host, self.s.frequency_hz, rtde_control.RTDEControlInterface.FLAG_UPLOAD_SCRIPT)
                self.ctrl = ctrl
                self.io = rtde_io.RTDEIOInterface(self.host)
                return
            except RuntimeError as exc:
                if "already in use" not in str(exc) or time.monotonic() + 0.2 > deadline:
                    raise
                time.sleep(0.2)  # waiting for the controller to free the earlier session's registers

    def configure(self) -> None:
        """TCP offset and the RTDE watchdog (the controller stops the program when not kicked)."""
        self.ctrl.setTcp(list(self.s.tcp))
        self.ctrl.setWatchdog(self.s.watchdog_hz)

    def power_up(self, deadline: float, allowed: bool = True) -> None:
        """Power on and release the brakes (dashboard), when the safety system allows it and
        the crew asked for it (`allowed`: never at a plain connect)."""
        mode = self._robot_mode()
        error = safety_error(self.robot, self._safety_mode(), p.RUNNING)
        if error is not None:
            raise error
        if mode == p.RUNNING:
            return
        if not allowed:
            raise CobotFaultError(self.robot, f"robot mode {p.ROBOT_MODES.get(mode)}: the box does "
                                  "not power the arm on or release its brakes by itself; a crew "
                                  "member acknowledges power_on (or does it at the pendant)", code=mode)
        if not self.s.power_on:
            raise CobotFaultError(self.robot, f"robot mode {p.ROBOT_MODES.get(mode)}; power_on is off")
        if mode in (p.POWER_OFF, p.POWER_ON):
            self.dash.powerOn()
            self._wait(lambda: self._robot_mode() == p.IDLE, deadline, "power on")
        self.dash.brakeRelease()
        self._wait(lambda: self._robot_mode() == p.RUNNING, deadline, "brake release")

    def recover(self, error: CobotError | None, timeout_s: float) -> None:
        """Clear a recoverable stop (unlock, restart safety), power up, restart the script."""
        deadline = time.monotonic() + timeout_s
        if self.ctrl is None or not self.connected():
            self.close()
            self.open(timeout_s, power=True)
            return
        try:
            safety = self._safety_mode()
            if safety == p.PROTECTIVE_STOP:
                try:
                    self.dash.unlockProtectiveStop()
                except RuntimeError as exc:  # logic_error: too soon after the stop
                    raise CobotProtectiveStopError(self.robot, f"controller refuses to unlock: {exc}") from None
            elif safety in (p.FAULT, 8):
                self.dash.restartSafety()
                self._wait(lambda: self._safety_mode() == p.NORMAL, deadline, "restart safety")
            elif safety in (p.SYSTEM_EMERGENCY_STOP, p.ROBOT_EMERGENCY_STOP):
                raise CobotEmergencyStopError(self.robot, "emergency stop still pressed: release it on site")
            self.dash.closeSafetyPopup()
            self.power_up(deadline)
            if not self.ctrl.isProgramRunning():
                self.ctrl.reuploadScript()
                self._wait(self.ctrl.isProgramRunning, deadline, "control script start")
            self.configure()
        except RuntimeError as exc:
            raise CobotConnectionError(self.robot, f"UR controller {self.host}: {exc}") from None

    def _wait(self, done: Any, deadline: float, what: str) -> None:
        while not done():
            if time.monotonic() > deadline:
                raise CobotTimeoutError(self.robot, f"{what} did not complete", "connect",
                                        self.s.connect_timeout_s)
            time.sleep(0.02)

    def _robot_mode(self) -> int:
        reply = self.dash.robotmode().split(":")[-1].strip()
        codes = {v: k for k, v in p.ROBOT_MODES.items()}
        return codes.get(reply, -1)

    def _safety_mode(self) -> int:
        reply = self.dash.safetystatus().split(":")[-1].strip()
        codes = {v: k for k, v in p.SAFETY_MODES.items()}
        return codes.get(reply, p.FAULT)

    # -- running ----------------------------------------------------------------------
    def connected(self) -> bool:
        """All RTDE links are up."""
        return bool(self.recv and self.ctrl and self.recv.isConnected() and self.ctrl.isConnected())

    def snapshot(self) -> Snapshot:
        """The controller's last reported state."""
        r = self.recv
        return Snapshot(
            time.monotonic(), r.getTimestamp(), self.connected(), r.getRobotMode(), r.getSafetyMode(),
            r.getSafetyStatusBits(), r.getRuntimeState(), tuple(r.getActualTCPPose()),
            r.getActualDigitalInputBits(), r.getActualDigitalOutputBits(),
        )

    def kick(self) -> None:
        """Feed the controller's RTDE watchdog."""
        self.ctrl.kickWatchdog()

    def move(self, kind: str, pose: list[float]) -> tuple[bool, int]:
        """Start an async moveJ (IK) or moveL; (acknowledged, async operation id before it)."""
        before = self.ctrl.getAsyncOperationProgressEx().operationId()
        if kind == "movel":
            ok = self.ctrl.moveL(pose, self.s.speed_l, self.s.accel_l, True)
        else:
            ok = self.ctrl.moveJ_IK(pose, self.s.speed_j, self.s.accel_j, True)
        return bool(ok), before

    def move_done(self, before: int) -> bool:
        """The async move started after operation `before` has finished."""
        status = self.ctrl.getAsyncOperationProgressEx()
        return status.operationId() != before and not status.isAsyncOperationRunning()

    def stop(self) -> None:
        """Decelerate the arm to standstill (stopL)."""
        if self.ctrl is not None and self.connected():
            self.ctrl.stopL(self.s.stop_decel, True)  # async: the worker keeps feeding the watchdog

    def grip(self, closed: bool) -> None:
        """Switch the gripper's digital output."""
        n = self.s.gripper_output
        if self.s.gripper_io == "tool":
            self.io.setToolDigitalOut(n, closed)
        else:
            self.io.setStandardDigitalOut(n, closed)

    def grip_confirmed(self, snap: Snapshot, closed: bool) -> bool:
        """The gripper's input reads the commanded state (True when no input is configured)."""
        return grip_confirmed(self.s, snap, closed)

    def close(self) -> None:
        """Stop the control script and disconnect everything (ur-rtde waits 0.5 s per link)."""
        if self.ctrl is not None and self.connected():
            try:
                self.ctrl.stopL(self.s.stop_decel, True)
                self.ctrl.stopScript()
            except RuntimeError:
                pass
        # ur-rtde closes the sockets at once, then sleeps 0.5 s in disconnect() (the GIL
        # released) and again in its destructor (the GIL held: every Python thread would
        # freeze). So disconnect() runs in a background thread and the objects are never freed.
        holders = [[x] for x in (self.ctrl, self.recv, self.io, self.dash) if x is not None]
        self.ctrl = self.recv = self.io = self.dash = None
        threads = [threading.Thread(target=_quiet_disconnect, args=(h,), daemon=True) for h in holders]
        del holders
        for t in threads:
            t.start()
            _CLOSING.add(t)
        for t in threads:
            t.join(timeout=0.05)


_CLOSING: set[threading.Thread] = set()
_OPENING = threading.Lock()


@atexit.register
def _finish_closing() -> None:
    """Let background disconnects end before the interpreter does (ur-rtde aborts otherwise)."""
    for t in list(_CLOSING):
        t.join(timeout=2.0)


def _quiet_disconnect(holder: list[Any]) -> None:
    link = holder.pop()
    try:
        link.disconnect()
    except RuntimeError:
        pass
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(link))  # no destructor: it would sleep holding the GIL
    del link
    _CLOSING.discard(threading.current_thread())
